use crate::cli::ModelArg;
use anyhow::{bail, Context};
use scores::bench::experiment::Plan;
use scores::bench::suite::{run_suite, SuiteModels, SuiteOptions};
use scores::compose::optimize::ComposeOptions;
use scores::model::Model;
use std::io::IsTerminal;
use std::path::PathBuf;

#[derive(Clone, Copy, Debug, clap::ValueEnum, PartialEq, Eq)]
enum ExperimentArg {
    /// Error against Gaussian noise on the box parameters (a).
    Noise,
    /// Error against the distance between the two groups (b).
    Distance,
    /// Error per iteration for the full method, its ablations and the baselines (c).
    Iterations,
    /// Missing or redundant parts for several re-synthesis thresholds (d).
    Flexible,
}

#[derive(clap::Args)]
pub struct Args {
    /// Dataset folder (from `scores import`); its test split is used.
    #[arg(long)]
    data: PathBuf,
    #[command(flatten)]
    model: ModelArg,
    /// An ablated model to compare in the iteration experiment: NAME=DIR (repeatable).
    #[arg(long = "ablation")]
    ablations: Vec<String>,
    /// The GRASS-style global denoising autoencoder baseline (`scores train --baseline global`).
    #[arg(long)]
    global_baseline: Option<PathBuf>,
    /// Experiments to run (comma separated).
    #[arg(
        long,
        value_enum,
        value_delimiter = ',',
        default_value = "noise,distance,iterations,flexible"
    )]
    experiments: Vec<ExperimentArg>,
    /// Test shapes to use (0: all).
    #[arg(long, default_value_t = 50)]
    shapes: usize,
    /// Partitions per shape (at most 12).
    #[arg(long, default_value_t = 2)]
    cases: usize,
    #[arg(long, default_value_t = 20)]
    iterations: usize,
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Re-synthesis: nodes tried per iteration (flexible experiment).
    #[arg(long, default_value_t = ComposeOptions::default().synthesis_candidates)]
    synthesis_candidates: usize,
    /// Re-synthesis: most substructures re-synthesised per composition.
    #[arg(long, default_value_t = ComposeOptions::default().max_resyntheses)]
    max_resyntheses: usize,
    /// Structural edits after adjustment: how much a kept completion may raise the mean
    /// internal node error.
    #[arg(long, default_value_t = ComposeOptions::default().edit_tolerance)]
    edit_tolerance: f64,
    /// Structural edits off (the generative decoder alone adds and removes parts).
    #[arg(long)]
    no_edits: bool,
    /// Also look for structural edits after every adjustment (flexible experiment).
    #[arg(long)]
    edits_after_adjustment: bool,
    /// Box noise of the fixed setting (iteration and flexible experiments), x the diagonal.
    #[arg(long, default_value_t = Plan::default().fixed_noise)]
    noise: f64,
    /// Group distance of the fixed setting (iteration and flexible experiments), x the diagonal.
    #[arg(long, default_value_t = Plan::default().fixed_distance)]
    distance: f64,
    /// Worker threads (default: all cores).
    #[arg(long)]
    threads: Option<usize>,
    /// Also write every output and its truth as shape files under OUT/shapes/ (for
    /// `scores eval`).
    #[arg(long)]
    save_shapes: bool,
    /// Output folder (CSV, JSON, PNG and results.md).
    #[arg(short, long)]
    out: PathBuf,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    use scores::bench::suite::Experiment;
    let opts = SuiteOptions {
        experiments: args
            .experiments
            .iter()
            .map(|e| match e {
                ExperimentArg::Noise => Experiment::Noise,
                ExperimentArg::Distance => Experiment::Distance,
                ExperimentArg::Iterations => Experiment::Iterations,
                ExperimentArg::Flexible => Experiment::Flexible,
            })
            .collect(),
        shapes: args.shapes,
        cases: args.cases,
        iterations: args.iterations,
        seed: args.seed,
        synthesis_candidates: args.synthesis_candidates,
        max_resyntheses: args.max_resyntheses,
        edit_tolerance: args.edit_tolerance,
        structural_edits: !args.no_edits,
        edits_after_adjustment: args.edits_after_adjustment,
        noise: args.noise,
        distance: args.distance,
        progress: std::io::stderr().is_terminal(),
        save_shapes: args.save_shapes,
    };
    // Bad values fail before any model is loaded.
    opts.validate()
        .map_err(|e| anyhow::anyhow!(flag_names(&e.to_string())))?;
    if let Some(t) = args.threads {
        rayon::ThreadPoolBuilder::new()
            .num_threads(t.max(1))
            .build_global()
            .context("setting up the worker threads")?;
    }
    let full = Model::open(&args.model.dir)
        .with_context(|| format!("loading the model {}", args.model.dir.display()))?;
    let mut ablations = Vec::new();
    for spec in &args.ablations {
        let Some((name, dir)) = spec.split_once('=') else {
            bail!("--ablation wants NAME=DIR, got {spec:?}");
        };
        let model = Model::open(dir).with_context(|| format!("loading the ablation model {dir}"))?;
        ablations.push((name.to_string(), model));
    }
    let global = match &args.global_baseline {
        Some(dir) => Some(
            scores::compose::baseline::GlobalDae::load(dir)
                .with_context(|| format!("loading the global baseline {}", dir.display()))?,
        ),
        None => None,
    };
    let models = SuiteModels {
        name: args.model.dir.display().to_string(),
        full: &full,
        ablations: &ablations,
        global: global.as_ref(),
    };
    let report = run_suite(&args.data, &models, &opts, &args.out)?;
    print!("{report}");
    Ok(())
}

/// The suite's option names as this command's flags.
fn flag_names(message: &str) -> String {
    message
        .replace("StructMerge cases", "--cases")
        .replace("StructMerge noise", "--noise")
        .replace("StructMerge distance", "--distance")
}
