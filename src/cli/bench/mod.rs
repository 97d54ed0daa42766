//! `scores bench ...`: evaluation jobs.

mod cross;

use clap::Subcommand;

#[derive(Subcommand)]
pub enum BenchCommand {
    /// Cross-shape merges (upper parts of A + lower parts of B) over random pairs: a
    /// plausibility scorecard of the input and of the composed output.
    Cross(cross::Args),
}

pub fn run(command: BenchCommand) -> anyhow::Result<()> {
    match command {
        BenchCommand::Cross(a) => cross::run(a),
    }
}
