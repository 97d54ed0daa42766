//! The `scores` command line: a thin layer of argument parsing over library calls.

mod bench;
mod complete;
mod compose;
mod demo;
mod eval;
mod evolve;
mod export;
mod import;
mod info;
mod models;
mod render;
mod serve;
mod spec;
mod train;

use clap::{Parser, Subcommand};
use std::path::PathBuf;

/// The shipped chair model (inside the binary), the default of every `--model`.
pub const DEFAULT_MODEL: &str = "chair";

/// A compose job's error with the job's field names as this command line's flags (the library
/// names `ComposeJob` fields; a user of `scores` knows the flags).
pub fn job_error(e: scores::Error) -> anyhow::Error {
    let text = e.to_string();
    let mapped = [
        ("offset of source", "--offset of source"),
        ("scale_to", "--scale-to"),
        ("parts_db", "--parts-db"),
        ("allow any_category", "pass --any-category"),
        ("needs at least one source", "needs at least one --source"),
    ]
    .iter()
    .fold(text.clone(), |t, (from, to)| t.replace(from, to));
    if mapped == text {
        e.into()
    } else {
        anyhow::anyhow!(mapped)
    }
}

/// `--model DIR`: a trained model folder (from `scores train`), shared by every command that
/// composes or scores shapes.
#[derive(clap::Args, Debug, Clone)]
pub struct ModelArg {
    /// Trained model folder (from `scores train`), or the name of a shipped model (`scores
    /// models` lists them: chair, partnet-chair, partnet-table, partnet-storage).
    #[arg(long = "model", value_name = "DIR", default_value = DEFAULT_MODEL)]
    pub dir: PathBuf,
}

#[derive(Parser)]
#[command(
    name = "scores",
    version,
    about = "Shape composition with recursive substructure priors"
)]
struct Cli {
    /// Log more (repeat for more detail).
    #[arg(short, long, action = clap::ArgAction::Count, global = true)]
    verbose: u8,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Import a dataset into shape JSON files plus an index.
    Import(import::Args),
    /// Summarise a shape file: parts, hierarchy depth, symmetry groups, size.
    Info(info::Args),
    /// List the models shipped inside the binary (usable as `--model NAME` from any folder).
    Models(models::Args),
    /// Draw a shape's boxes (and part meshes) to a PNG picture.
    Render(render::Args),
    /// Export a shape's geometry to OBJ, PLY or binary glTF (.glb).
    Export(export::Args),
    /// Run the main job on the bundled data: import, then compose GRASS and PSB chairs.
    Demo(demo::Args),
    /// Compose a shape from parts of several source shapes.
    Compose(compose::Args),
    /// Scan completion: fit boxes to a segmented point scan and compose them.
    Complete(complete::Args),
    /// The interactive tool: a local web page to compose parts of two shapes.
    Serve(serve::Args),
    /// Set evolution: grow a population of shapes by crossover and composition.
    Evolve(evolve::Args),
    /// Train the SCORES networks (VQ-VAE, denoising, synthesis) on a dataset.
    Train(train::Args),
    /// Score predicted shapes against ground truth: merge error, shape Chamfer distance, part
    /// and connectivity accuracy.
    Eval(eval::Args),
    /// Benchmarks: evaluation jobs writing CSV, JSON and PNG results.
    #[command(subcommand)]
    Bench(bench::BenchCommand),
}

/// `--split` of commands that take shapes from a dataset: test, train or all (`None`).
fn split_arg(s: &str) -> anyhow::Result<Option<scores::io::Split>> {
    Ok(match s {
        "test" => Some(scores::io::Split::Test),
        "train" => Some(scores::io::Split::Train),
        "all" => None,
        other => anyhow::bail!("--split must be test, train or all, not {other:?}"),
    })
}

/// Runs the CLI and returns the process exit code.
pub fn run() -> i32 {
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) => {
            let _ = e.print();
            return if e.use_stderr() { 2 } else { 0 };
        }
    };
    let level = match cli.verbose {
        0 => "warn,scores=info",
        1 => "info,scores=debug",
        _ => "debug,scores=trace",
    };
    let filter = tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| level.into());
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .try_init();
    let result = match cli.command {
        Command::Import(a) => import::run(a),
        Command::Info(a) => info::run(a),
        Command::Eval(a) => eval::run(a),
        Command::Models(a) => models::run(a),
        Command::Render(a) => render::run(a),
        Command::Export(a) => export::run(a),
        Command::Train(a) => train::run(a),
        Command::Compose(a) => compose::run(a),
        Command::Demo(a) => demo::run(a),
        Command::Evolve(a) => evolve::run(a),
        Command::Complete(a) => complete::run(a),
        Command::Serve(a) => serve::run(a),
        Command::Bench(c) => bench::run(c),
    };
    match result {
        Ok(()) => 0,
        Err(e) => {
            eprintln!("error: {}", error_chain(&e));
            1
        }
    }
}

/// The error and its causes joined by ": ", leaving out a cause whose text the message already
/// holds (library errors quote their OS error, which is also their source).
pub fn error_chain(e: &anyhow::Error) -> String {
    let mut msg = String::new();
    for cause in e.chain() {
        let text = cause.to_string();
        if msg.contains(&text) {
            continue;
        }
        if !msg.is_empty() {
            msg.push_str(": ");
        }
        msg.push_str(&text);
    }
    msg
}
