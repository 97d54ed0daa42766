//! `scores bench ...`: evaluation jobs writing CSV, JSON and PNG results.

mod cross;
mod energy;
mod scan;
mod speed;
mod structmerge;

use clap::Subcommand;

#[derive(Subcommand)]
pub enum BenchCommand {
    /// StructMerge: merge error under noise, displacement, per iteration, and flexible merges.
    Structmerge(structmerge::Args),
    /// Cross-shape merges (upper parts of A + lower parts of B) over random pairs: a
    /// plausibility scorecard of the input and of the composed output.
    Cross(cross::Args),
    /// Does the composition energy see contact: real test shapes against themselves with
    /// their lower parts lowered (and `--fit`: the detachment weight fitted on training shapes).
    Energy(energy::Args),
    /// Scan completion: synthetic scans of test shapes with the lowest box unscanned.
    Scan(scan::Args),
    /// Time compositions (30 parts; merges of 5 to 8 parts) and the share of each step.
    Speed(speed::Args),
}

pub fn run(command: BenchCommand) -> anyhow::Result<()> {
    match command {
        BenchCommand::Structmerge(a) => structmerge::run(a),
        BenchCommand::Cross(a) => cross::run(a),
        BenchCommand::Energy(a) => energy::run(a),
        BenchCommand::Speed(a) => speed::run(a),
        BenchCommand::Scan(a) => scan::run(a),
    }
}
