use crate::cli::ModelArg;
use anyhow::{bail, Context};
use scores::bench::experiment::{
    markdown_table, plot_against_x, plot_iterations, run as run_trials, summarize, trials, write_tables,
    Method, Plan, Summary,
};
use scores::bench::merge::Flex;
use scores::bench::structmerge::{Suite, MAX_PARTITIONS};
use scores::compose::optimize::{ComposeOptions, CompositionModel};
use scores::io::dataset::{DatasetIndex, Split};
use scores::model::Model;
use std::fmt::Write as _;
use std::io::IsTerminal;
use std::path::PathBuf;

#[derive(Clone, Copy, Debug, clap::ValueEnum, PartialEq, Eq)]
enum Experiment {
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
    experiments: Vec<Experiment>,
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
    /// Output folder (CSV, JSON, PNG and results.md).
    #[arg(short, long)]
    out: PathBuf,
}

struct Loaded {
    name: String,
    model: Model,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    if args.cases == 0 || args.cases > MAX_PARTITIONS {
        bail!("--cases must be 1 to {MAX_PARTITIONS}, got {}", args.cases);
    }
    if let Some(t) = args.threads {
        rayon::ThreadPoolBuilder::new()
            .num_threads(t.max(1))
            .build_global()
            .context("setting up the worker threads")?;
    }
    let index = DatasetIndex::load(&args.data)?;
    let mut shapes = index.load_shapes(&args.data, Some(Split::Test))?;
    shapes.retain(|s| s.parts.len() >= 2 && s.hierarchy.is_some());
    shapes.sort_by(|a, b| a.id.cmp(&b.id));
    if args.shapes > 0 {
        // A seeded choice, so a small run is not biased to one end of the id order.
        use rand::seq::SliceRandom;
        use rand::SeedableRng;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(args.seed);
        shapes.shuffle(&mut rng);
        shapes.truncate(args.shapes);
    }
    if shapes.is_empty() {
        bail!(
            "{}: the test split has no shapes with two or more parts",
            args.data.display()
        );
    }
    let suite = Suite::generate(shapes.iter().map(|s| (s.id.as_str(), s.parts.len())), args.seed);
    std::fs::create_dir_all(&args.out).with_context(|| format!("creating {}", args.out.display()))?;
    suite.save(args.out.join("suite.json"))?;

    let full = Model::load(&args.model.dir)
        .with_context(|| format!("loading the model {}", args.model.dir.display()))?;
    let mut ablated = Vec::new();
    for spec in &args.ablations {
        let Some((name, dir)) = spec.split_once('=') else {
            bail!("--ablation wants NAME=DIR, got {spec:?}");
        };
        let model = Model::load(dir).with_context(|| format!("loading the ablation model {dir}"))?;
        ablated.push(Loaded {
            name: name.to_string(),
            model,
        });
    }
    let global = match &args.global_baseline {
        Some(dir) => Some(
            scores::compose::baseline::GlobalDae::load(dir)
                .with_context(|| format!("loading the global baseline {}", dir.display()))?,
        ),
        None => None,
    };
    let base = ComposeOptions {
        iterations: args.iterations,
        eta_threshold: 1.0,
        seed: args.seed,
        // The paper's acceptance rule (energy only); the contact guard is its own method.
        keep_contact: false,
        synthesis_candidates: args.synthesis_candidates,
        max_resyntheses: args.max_resyntheses,
        edit_tolerance: args.edit_tolerance,
        structural_edits: !args.no_edits,
        edits_after_adjustment: args.edits_after_adjustment,
        ..ComposeOptions::default()
    };
    let progress = std::io::stderr().is_terminal();
    for (name, v) in [("--noise", args.noise), ("--distance", args.distance)] {
        if !(v.is_finite() && (0.0..=2.0).contains(&v)) {
            bail!("{name} must be between 0 and 2, got {v}");
        }
    }
    let plan = Plan {
        fixed_noise: args.noise,
        fixed_distance: args.distance,
        ..Plan::default()
    };
    let mut report = format!(
        "# StructMerge results\n\n{} test shapes of `{}`, {} partitions each, {} iterations, seed {}.\n\
         Model `{}`. Merge error: sum over ground-truth boxes (symmetry instances included) of the squared\n\
         L2 distance of the 12 box parameters; see `scores::bench::merge::score`.\n\n",
        shapes.len(),
        args.data.display(),
        args.cases,
        args.iterations,
        args.seed,
        args.model.dir.display()
    );
    let t0 = std::time::Instant::now();
    let full = &full;
    let ablated = &ablated[..];
    let global = global.as_ref();
    // GRASS denoises in one pass over the given hierarchy; the iterative variant gets the same
    // loop as SCORES without re-synthesis.
    let one_pass = ComposeOptions {
        iterations: 1,
        resample: false,
        ..scores::compose::baseline::GlobalDae::options(&base)
    };
    for exp in &args.experiments {
        let te = std::time::Instant::now();
        match exp {
            Experiment::Noise | Experiment::Distance => {
                let (name, x_name, settings) = if *exp == Experiment::Noise {
                    ("noise", "noise", plan.noise_settings())
                } else {
                    ("distance", "distance", plan.distance_settings())
                };
                let mut methods = vec![method("input", None, base.clone())];
                if let Some(g) = global {
                    methods.push(method("global DAE", Some(g), one_pass.clone()));
                }
                methods.push(method("SCORES", Some(full), base.clone()));
                let ts = trials(&shapes, &suite, args.cases, &settings);
                eprintln!("{name}: {} trials x {} methods", ts.len(), methods.len());
                let (records, failures) = run_trials(&methods, &shapes, &ts, args.seed, progress);
                let names: Vec<String> = methods.iter().map(|m| m.name.clone()).collect();
                let summary = summarize(&names, &records, &failures);
                write_tables(&args.out, name, &summary, &records)?;
                plot_against_x(
                    &args.out.join(format!("{name}.png")),
                    &format!("StructMerge: merge error vs {x_name}"),
                    &format!("{x_name} (fraction of the shape diagonal)"),
                    &names,
                    &summary,
                )?;
                let fixed = if *exp == Experiment::Noise {
                    format!("distance {}", plan.fixed_distance)
                } else {
                    format!("noise {}", plan.fixed_noise)
                };
                let _ = write!(
                    report,
                    "## Merge error vs {x_name} ({fixed})\n\nMean merge error (mean ratio output/input in brackets); `{name}.png`, `{name}.csv`.\n\n{}\n",
                    markdown_table(x_name, &names, &summary, &cell)
                );
            }
            Experiment::Iterations => {
                let mut methods = vec![
                    method("input", None, base.clone()),
                    method("SCORES", Some(full), base.clone()),
                    method(
                        "SCORES + contact guard",
                        Some(full),
                        ComposeOptions {
                            keep_contact: true,
                            ..base.clone()
                        },
                    ),
                    method(
                        "No Hierarchy Resampling",
                        Some(full),
                        ComposeOptions {
                            resample: false,
                            ..base.clone()
                        },
                    ),
                ];
                for a in ablated {
                    methods.push(method(&a.name, Some(&a.model), base.clone()));
                }
                if let Some(g) = global {
                    methods.push(method("global DAE", Some(g), one_pass.clone()));
                    methods.push(method(
                        "global DAE, iterated",
                        Some(g),
                        scores::compose::baseline::GlobalDae::options(&base),
                    ));
                }
                let settings = vec![(0.0, plan.fixed_setting(Flex::Exact))];
                let ts = trials(&shapes, &suite, args.cases, &settings);
                eprintln!("iterations: {} trials x {} methods", ts.len(), methods.len());
                let (records, failures) = run_trials(&methods, &shapes, &ts, args.seed, progress);
                let names: Vec<String> = methods.iter().map(|m| m.name.clone()).collect();
                let summary = summarize(&names, &records, &failures);
                write_tables(&args.out, "iterations", &summary, &records)?;
                plot_iterations(
                    &args.out.join("iterations.png"),
                    &format!(
                        "StructMerge: merge error per iteration (noise {}, distance {})",
                        plan.fixed_noise, plan.fixed_distance
                    ),
                    &summary,
                )?;
                let _ = write!(
                    report,
                    "## Full method, ablations and baselines (noise {}, distance {})\n\n\
                     | method | merge error | std. error | output/input | seconds per merge |\n|---|---|---|---|---|\n",
                    plan.fixed_noise, plan.fixed_distance
                );
                for s in &summary {
                    let _ = writeln!(
                        report,
                        "| {} | {:.4} | {:.4} | {:.3} | {:.3} |",
                        s.method, s.output_error, s.output_error_se, s.ratio, s.seconds
                    );
                }
                report.push_str("\n`iterations.png` plots the mean error after each iteration.\n\n");
            }
            Experiment::Flexible => {
                let mut all_summary: Vec<Summary> = Vec::new();
                let mut all_records = Vec::new();
                let mut names = Vec::new();
                for flex in &plan.flex_cases {
                    let settings = vec![(0.0, plan.fixed_setting(*flex))];
                    let ts = trials(&shapes, &suite, args.cases, &settings);
                    let methods: Vec<Method> = plan
                        .etas
                        .iter()
                        .map(|&eta| {
                            method(
                                &format!("{} eta={eta}", flex.name()),
                                Some(full),
                                // As `scores compose` runs: adding and removing parts
                                // under the contact guard.
                                ComposeOptions {
                                    eta_threshold: eta,
                                    keep_contact: true,
                                    ..base.clone()
                                },
                            )
                        })
                        .chain(std::iter::once(method(
                            &format!("{} input", flex.name()),
                            None,
                            base.clone(),
                        )))
                        .collect();
                    eprintln!(
                        "flexible {}: {} trials x {} thresholds",
                        flex.name(),
                        ts.len(),
                        plan.etas.len()
                    );
                    let (records, failures) = run_trials(&methods, &shapes, &ts, args.seed, progress);
                    let ns: Vec<String> = methods.iter().map(|m| m.name.clone()).collect();
                    all_summary.extend(summarize(&ns, &records, &failures));
                    all_records.extend(records);
                    names.extend(ns);
                }
                write_tables(&args.out, "flexible", &all_summary, &all_records)?;
                // One group per corruption, one bar per threshold (and the input).
                let mut chart = scores::plot::BarChart::new("Flexible composition: structure restored");
                chart.y_label = "fraction of merges".into();
                chart.categories = plan.flex_cases.iter().map(|f| f.name()).collect();
                let labels: Vec<String> = plan
                    .etas
                    .iter()
                    .map(|e| format!("eta={e}"))
                    .chain(std::iter::once("input".to_string()))
                    .collect();
                for label in &labels {
                    let values = plan
                        .flex_cases
                        .iter()
                        .map(|f| {
                            all_summary
                                .iter()
                                .find(|s| s.method == format!("{} {label}", f.name()))
                                .map_or(0.0, |s| s.restored)
                        })
                        .collect();
                    let name = match label.strip_prefix("eta=") {
                        Some(eta) => format!("eta_T {eta}"),
                        None => "input".to_string(),
                    };
                    chart.series.push(scores::plot::BarSeries::new(name, values));
                }
                chart.save_png(&args.out.join("flexible.png"))?;
                let _ = write!(
                    report,
                    "## Flexible composition (noise {}, distance {})\n\n\
                     A part is left out (`missing`) or duplicated with a 3% shift (`redundant`); `lowest` is\n\
                     the part reaching lowest (a leg), `highest` the one reaching highest (the back).\n\n\
                     *restored*: the truth's box count, every kept part still there and a missing part put back\n\
                     in its slot (within {:.0}% of the diagonal, in the output's own frame; see\n\
                     `bench::merge::structure_restored`).\n\n\
                     | case | eta_T | restored | box count restored | merge error | parts added | parts removed |\n|---|---|---|---|---|---|---|\n",
                    plan.fixed_noise,
                    plan.fixed_distance,
                    100.0 * scores::bench::merge::SLOT_TOLERANCE
                );
                for s in &all_summary {
                    let rs: Vec<_> = all_records.iter().filter(|r| r.method == s.method).collect();
                    let n = rs.len().max(1) as f64;
                    let added = rs.iter().map(|r| r.outcome.parts_added as f64).sum::<f64>() / n;
                    let removed = rs.iter().map(|r| r.outcome.parts_removed as f64).sum::<f64>() / n;
                    let (case, eta) = s.method.rsplit_once(' ').unwrap_or((&s.method, ""));
                    let _ = writeln!(
                        report,
                        "| {case} | {} | {:.1}% | {:.1}% | {:.4} | {added:.2} | {removed:.2} |",
                        eta.trim_start_matches("eta="),
                        100.0 * s.restored,
                        100.0 * s.count_restored,
                        s.output_error
                    );
                }
                report.push('\n');
            }
        }
        eprintln!("  done in {:.1} s", te.elapsed().as_secs_f64());
    }
    let _ = writeln!(
        report,
        "Wall time {:.1} s on {} threads.",
        t0.elapsed().as_secs_f64(),
        rayon::current_num_threads()
    );
    scores::error::write_file(args.out.join("results.md"), report.as_bytes())?;
    print!("{report}");
    Ok(())
}

fn method<'a>(
    name: &str,
    model: Option<&'a (dyn CompositionModel + Sync)>,
    options: ComposeOptions,
) -> Method<'a> {
    Method {
        name: name.to_string(),
        model,
        options,
    }
}

fn cell(s: &Summary) -> String {
    format!("{:.4} ({:.2})", s.output_error, s.ratio)
}
