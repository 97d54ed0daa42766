//! `scores bench ...`: the evaluation commands.

mod structmerge;

#[derive(clap::Subcommand)]
pub enum BenchCommand {
    /// StructMerge: merge error under noise, displacement, per iteration, and flexible merges.
    Structmerge(structmerge::Args),
}

#[derive(clap::Args)]
pub struct Args {
    #[command(subcommand)]
    command: BenchCommand,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    match args.command {
        BenchCommand::Structmerge(a) => structmerge::run(a),
    }
}
