//! `scores bench cross`: cross-shape merges over random source pairs, scored by the
//! plausibility scorecard before and after composition.

use crate::cli::ModelArg;
use indicatif::{ProgressBar, ProgressStyle};
use scores::bench::cross::{
    pick_pairs, picture_grid, run_pairs, sources_csv, summarize, summary_chart, to_csv, CrossOptions,
    CutRule, PairOutcome,
};
use scores::bench::scorecard::{Scorecard, ScorecardOptions};
use scores::compose::optimize::ComposeOptions;
use scores::error::write_file;
use scores::io::{save_shape, DatasetIndex, Split};
use scores::model::Model;
use scores::render::save_png;
use std::path::PathBuf;
use std::time::Instant;

/// Files the benchmark writes into its output folder (plus `shapes/`).
const OUTPUT_FILES: &[&str] = &[
    "pairs.csv",
    "sources.csv",
    "summary.json",
    "scorecard.png",
    "before_after.png",
];

#[derive(Clone, Copy, clap::ValueEnum)]
enum Cut {
    /// At the seat's centre height (the widest vertically-thin part).
    Seat,
    /// At the median part centre height.
    Median,
}

#[derive(Clone, Copy, clap::ValueEnum)]
enum SplitArg {
    Test,
    Train,
    All,
}

#[derive(clap::Args)]
pub struct Args {
    /// Dataset folder (with index.json), e.g. one made by `scores import grass`.
    #[arg(long)]
    data: PathBuf,
    #[command(flatten)]
    model: ModelArg,
    /// Number of random (A, B) pairs.
    #[arg(long, default_value_t = 100)]
    pairs: usize,
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Which shapes of the dataset to draw pairs from.
    #[arg(long, value_enum, default_value = "test")]
    split: SplitArg,
    /// Only the shapes of this category (datasets that mix several, e.g. ShapeAssembly's
    /// chair, table and storage).
    #[arg(long)]
    category: Option<String>,
    /// Where to cut each shape into upper (from A) and lower (from B) parts.
    #[arg(long, value_enum, default_value = "seat")]
    cut: Cut,
    /// Re-synthesis threshold (1 = never add or remove parts).
    #[arg(long, default_value_t = 0.7)]
    eta: f64,
    /// Most composition iterations.
    #[arg(long, default_value_t = 20)]
    iterations: usize,
    /// Boxes this close (relative to the shape diagonal) touch.
    #[arg(long, default_value_t = 0.02)]
    contact_tolerance: f64,
    /// Box corners this close (relative to the diagonal) to the lowest point rest on the ground.
    #[arg(long, default_value_t = 0.03)]
    ground_tolerance: f64,
    /// Merges drawn in before_after.png (the first ones).
    #[arg(long, default_value_t = 6)]
    pictures: usize,
    /// Output folder.
    #[arg(short, long)]
    out: PathBuf,
    /// Replace the results of an earlier run in the output folder.
    #[arg(long)]
    force: bool,
    /// Score the optimiser's boxes without the docking step `scores compose` runs after it.
    #[arg(long)]
    no_docking: bool,
    /// Leave the sources as placed instead of attaching them at their seams.
    #[arg(long)]
    no_attach: bool,
    /// Skip the network's local adjustment (hierarchy inference, attachment and structural
    /// changes only).
    #[arg(long)]
    no_adjustment: bool,
    /// Compose each shape's upper parts with its own lower parts, in place: a real shape
    /// should come back as it was (the first --pairs shapes of the split).
    #[arg(long)]
    in_place: bool,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let start = Instant::now();
    anyhow::ensure!(args.pairs > 0, "--pairs must be at least 1");
    anyhow::ensure!(
        args.eta.is_finite() && args.eta >= 0.0,
        "--eta must be a number >= 0, got {}",
        args.eta
    );
    anyhow::ensure!(
        args.contact_tolerance.is_finite() && args.contact_tolerance >= 0.0,
        "--contact-tolerance must be a number >= 0, got {}",
        args.contact_tolerance
    );
    anyhow::ensure!(
        args.ground_tolerance.is_finite() && args.ground_tolerance >= 0.0,
        "--ground-tolerance must be a number >= 0, got {}",
        args.ground_tolerance
    );
    if !args.force && OUTPUT_FILES.iter().any(|f| args.out.join(f).exists()) {
        anyhow::bail!(
            "{} holds results of an earlier run; choose another folder or pass --force",
            args.out.display()
        );
    }
    let mut index = DatasetIndex::load(&args.data)?;
    if let Some(cat) = &args.category {
        index = scores::train::data::select_category(&index, cat)
            .map_err(|e| anyhow::anyhow!("--category {cat} in {}: {e}", args.data.display()))?;
    }
    let split = match args.split {
        SplitArg::Test => Some(Split::Test),
        SplitArg::Train => Some(Split::Train),
        SplitArg::All => None,
    };
    let shapes = index.load_shapes(&args.data, split)?;
    anyhow::ensure!(
        shapes.len() >= 2,
        "{} has {} shapes in the chosen split; need at least two",
        args.data.display(),
        shapes.len()
    );
    let model = Model::open(&args.model.dir)?;
    let opts = CrossOptions {
        pairs: args.pairs,
        seed: args.seed,
        cut: match args.cut {
            Cut::Seat => CutRule::Seat,
            Cut::Median => CutRule::Median,
        },
        compose: ComposeOptions {
            eta_threshold: args.eta,
            iterations: args.iterations,
            seed: args.seed,
            adjust: !args.no_adjustment,
            ..Default::default()
        },
        scorecard: ScorecardOptions {
            contact_tolerance: args.contact_tolerance,
            ground_tolerance: args.ground_tolerance,
        },
        docking: (!args.no_docking).then(scores::transfer::docking::DockingOptions::default),
        attach: !args.no_attach,
        in_place: args.in_place,
    };
    let pairs = pick_pairs(&shapes, &opts);
    anyhow::ensure!(
        !pairs.is_empty(),
        "no pair of shapes has both upper and lower parts"
    );
    if pairs.len() < args.pairs {
        eprintln!("only {} pairs are possible", pairs.len());
    }
    let bar = ProgressBar::new(pairs.len() as u64);
    bar.set_style(
        ProgressStyle::with_template("merges [{bar:30}] {pos}/{len} ({elapsed}, eta {eta})")
            .expect("template")
            .progress_chars("=> "),
    );
    let outcomes = run_pairs(&model, &shapes, &pairs, &opts, &|| bar.inc(1));
    bar.finish_and_clear();
    let mut ok: Vec<PairOutcome> = Vec::new();
    let mut failed = 0;
    for o in outcomes {
        match o {
            Ok(o) => ok.push(o),
            Err(e) => {
                failed += 1;
                eprintln!("skipped: {e}");
            }
        }
    }
    anyhow::ensure!(!ok.is_empty(), "every merge failed");
    let results: Vec<_> = ok.iter().map(|o| o.result.clone()).collect();
    // What the real shapes of the split score, for reference.
    let sources: Vec<Scorecard> = shapes
        .iter()
        .map(|s| Scorecard::of(s, &opts.scorecard))
        .collect::<scores::Result<_>>()?;
    let summary = summarize(&results, &sources, failed, &opts, start.elapsed().as_secs_f64());

    let dir = &args.out;
    std::fs::create_dir_all(dir.join("shapes"))?;
    for o in &ok {
        save_shape(&o.input, dir.join("shapes").join(format!("{}.json", o.input.id)))?;
        save_shape(
            &o.output,
            dir.join("shapes").join(format!("{}.json", o.output.id)),
        )?;
    }
    write_file(dir.join("pairs.csv"), to_csv(&results).as_bytes())?;
    write_file(dir.join("sources.csv"), sources_csv(&shapes, &sources).as_bytes())?;
    write_file(
        dir.join("summary.json"),
        serde_json::to_string_pretty(&summary)?.as_bytes(),
    )?;
    save_png(&summary_chart(&summary)?, &dir.join("scorecard.png"))?;
    let shown: Vec<&PairOutcome> = ok.iter().take(args.pictures.max(1)).collect();
    save_png(&picture_grid(&shown, 3)?, &dir.join("before_after.png"))?;

    println!(
        "{} merges ({} failed) of {} shapes, {:.1} s",
        summary.pairs,
        failed,
        shapes.len(),
        summary.seconds
    );
    println!(
        "{:<26} {:>10} {:>10} {:>9} {:>7} {:>10}",
        "measure", "input", "composed", "improved", "worse", "sources"
    );
    for m in &summary.measures {
        println!(
            "{:<26} {:>10.4} {:>10.4} {:>8.0}% {:>6.0}% {:>10.4}",
            m.name,
            m.mean_input,
            m.mean_output,
            100.0 * m.improved,
            100.0 * m.worse,
            m.mean_sources
        );
    }
    println!(
        "energy {:.3} -> {:.3}; {:.0}% of pairs re-synthesised parts; {:.0}% kept attached; kept parts moved {:.4} of the diagonal on average",
        summary.mean_initial_energy,
        summary.mean_final_energy,
        100.0 * summary.resynthesized,
        100.0 * summary.attached,
        summary.mean_part_shift
    );
    println!(
        "output against its input: SCD {:.5}, part accuracy {:.3}, connectivity {:.3} (assembly metrics, unit diagonal)",
        summary.mean_change_scd, summary.mean_change_part_accuracy, summary.mean_change_connectivity
    );
    println!("results in {}", dir.display());
    Ok(())
}
