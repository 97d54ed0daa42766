//! `scores bench ...`: the evaluation benchmarks, one subcommand each.

mod speed;

use clap::Subcommand;

#[derive(Subcommand)]
pub enum BenchCommand {
    /// Time compositions (30 parts; merges of 5 to 8 parts) and the share of each step.
    Speed(speed::Args),
}

pub fn run(cmd: BenchCommand) -> anyhow::Result<()> {
    match cmd {
        BenchCommand::Speed(a) => speed::run(a),
    }
}
