//! The StructMerge suite (paper, section 6.1): experiments a-d on a dataset's test split, each
//! writing CSV, JSON and PNG files, and a `results.md` summing them up ([`run_suite`]).

use super::experiment::{
    markdown_table, plot_against_x, plot_iterations, run as run_trials, summarize, trials, write_tables,
    Method, Plan, Summary,
};
use super::merge::Flex;
use super::structmerge::{Suite, MAX_PARTITIONS};
use crate::compose::baseline::GlobalDae;
use crate::compose::optimize::{ComposeOptions, CompositionModel};
use crate::error::{Error, Result};
use crate::io::dataset::{DatasetIndex, Split};
use crate::model::Model;
use std::fmt::Write as _;
use std::path::Path;

/// The experiments of the suite.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Experiment {
    /// Error against Gaussian noise on the box parameters (a).
    Noise,
    /// Error against the distance between the two groups (b).
    Distance,
    /// Error per iteration for the full method, its ablations and the baselines (c).
    Iterations,
    /// Missing or redundant parts for several re-synthesis thresholds (d).
    Flexible,
}

/// What the suite runs; [`SuiteOptions::validate`] checks the ranges.
#[derive(Debug, Clone)]
pub struct SuiteOptions {
    /// Experiments to run, in order.
    pub experiments: Vec<Experiment>,
    /// Test shapes to use, a seeded choice (0: all).
    pub shapes: usize,
    /// Partitions per shape (1 to [`MAX_PARTITIONS`]).
    pub cases: usize,
    /// Composition iterations per merge.
    pub iterations: usize,
    /// Seed of the shape choice, the partitions and the compositions.
    pub seed: u64,
    /// Re-synthesis: nodes tried per iteration (flexible experiment).
    pub synthesis_candidates: usize,
    /// Re-synthesis: most substructures re-synthesised per composition.
    pub max_resyntheses: usize,
    /// How much a kept completion may raise the mean internal node error.
    pub edit_tolerance: f64,
    /// Structural edits on (off: the generative decoder alone adds and removes parts).
    pub structural_edits: bool,
    /// Also look for structural edits after every adjustment (flexible experiment).
    pub edits_after_adjustment: bool,
    /// Box noise of the fixed setting (iteration and flexible experiments), x the diagonal.
    pub noise: f64,
    /// Group distance of the fixed setting, x the diagonal.
    pub distance: f64,
    /// Show progress bars.
    pub progress: bool,
    /// Also write every output and its truth as shape files under `shapes/` (see
    /// [`save_shapes`]), for `scores eval` or other tools.
    pub save_shapes: bool,
}

impl Default for SuiteOptions {
    fn default() -> Self {
        let compose = ComposeOptions::default();
        SuiteOptions {
            experiments: vec![
                Experiment::Noise,
                Experiment::Distance,
                Experiment::Iterations,
                Experiment::Flexible,
            ],
            shapes: 50,
            cases: 2,
            iterations: 20,
            seed: 0,
            synthesis_candidates: compose.synthesis_candidates,
            max_resyntheses: compose.max_resyntheses,
            edit_tolerance: compose.edit_tolerance,
            structural_edits: true,
            edits_after_adjustment: false,
            noise: Plan::default().fixed_noise,
            distance: Plan::default().fixed_distance,
            progress: false,
            save_shapes: false,
        }
    }
}

impl SuiteOptions {
    /// Checks the counts and the fixed setting (noise and distance between 0 and 2).
    pub fn validate(&self) -> Result<()> {
        if self.cases == 0 || self.cases > MAX_PARTITIONS {
            return Err(Error::invalid(
                "StructMerge cases",
                format!("must be 1 to {MAX_PARTITIONS}, got {}", self.cases),
            ));
        }
        for (name, v) in [("noise", self.noise), ("distance", self.distance)] {
            if !(v.is_finite() && (0.0..=2.0).contains(&v)) {
                return Err(Error::invalid(
                    format!("StructMerge {name}"),
                    format!("must be between 0 and 2, got {v}"),
                ));
            }
        }
        Ok(())
    }
}

/// The models the suite compares.
pub struct SuiteModels<'a> {
    /// How the full model is named in the report (e.g. its folder).
    pub name: String,
    /// The full SCORES model.
    pub full: &'a Model,
    /// Ablated models for the iteration experiment, with their names.
    pub ablations: &'a [(String, Model)],
    /// The GRASS-style global denoising autoencoder baseline, when given.
    pub global: Option<&'a GlobalDae>,
}

/// Runs the chosen experiments on the test split of the dataset at `data`, writes every table,
/// chart and `results.md` into `out`, and returns the text of `results.md`.
pub fn run_suite(data: &Path, models: &SuiteModels, opts: &SuiteOptions, out: &Path) -> Result<String> {
    opts.validate()?;
    let index = DatasetIndex::load(data)?;
    let mut shapes = index.load_shapes(data, Some(Split::Test))?;
    shapes.retain(|s| s.parts.len() >= 2 && s.hierarchy.is_some());
    shapes.sort_by(|a, b| a.id.cmp(&b.id));
    if opts.shapes > 0 {
        // A seeded choice, so a small run is not biased to one end of the id order.
        use rand::seq::SliceRandom;
        use rand::SeedableRng;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(opts.seed);
        shapes.shuffle(&mut rng);
        shapes.truncate(opts.shapes);
    }
    if shapes.is_empty() {
        return Err(Error::invalid(
            data.display().to_string(),
            "the test split has no shapes with two or more parts",
        ));
    }
    let suite = Suite::generate(shapes.iter().map(|s| (s.id.as_str(), s.parts.len())), opts.seed);
    std::fs::create_dir_all(out).map_err(|e| Error::io(out, e))?;
    suite.save(out.join("suite.json"))?;

    let base = ComposeOptions {
        iterations: opts.iterations,
        eta_threshold: 1.0,
        seed: opts.seed,
        // The paper's acceptance rule (energy only); the contact guard is its own method.
        keep_contact: false,
        synthesis_candidates: opts.synthesis_candidates,
        max_resyntheses: opts.max_resyntheses,
        edit_tolerance: opts.edit_tolerance,
        structural_edits: opts.structural_edits,
        edits_after_adjustment: opts.edits_after_adjustment,
        ..ComposeOptions::default()
    };
    let progress = opts.progress;
    let plan = Plan {
        fixed_noise: opts.noise,
        fixed_distance: opts.distance,
        ..Plan::default()
    };
    let mut report = format!(
        "# StructMerge results\n\n{} test shapes of `{}`, {} partitions each, {} iterations, seed {}.\n\
         Model `{}`. Merge error: sum over ground-truth boxes (symmetry instances included) of the squared\n\
         L2 distance of the 12 box parameters; see `crate::bench::merge::score`.\n\n",
        shapes.len(),
        data.display(),
        opts.cases,
        opts.iterations,
        opts.seed,
        models.name
    );
    let t0 = std::time::Instant::now();
    let full = models.full;
    let ablated = models.ablations;
    let global = models.global;
    // GRASS denoises in one pass over the given hierarchy; the iterative variant gets the same
    // loop as SCORES without re-synthesis.
    let one_pass = ComposeOptions {
        iterations: 1,
        resample: false,
        ..crate::compose::baseline::GlobalDae::options(&base)
    };
    for exp in &opts.experiments {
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
                    methods.push(method(
                        "global DAE",
                        Some(g as &(dyn CompositionModel + Sync)),
                        one_pass.clone(),
                    ));
                }
                methods.push(method("SCORES", Some(full), base.clone()));
                let ts = trials(&shapes, &suite, opts.cases, &settings);
                tracing::info!("{name}: {} trials x {} methods", ts.len(), methods.len());
                let (records, failures) = run_trials(&methods, &shapes, &ts, opts.seed, progress);
                let names: Vec<String> = methods.iter().map(|m| m.name.clone()).collect();
                let summary = summarize(&names, &records, &failures);
                write_tables(out, name, &summary, &records)?;
                if opts.save_shapes {
                    save_shapes(&out.join("shapes").join(name), &records)?;
                }
                plot_against_x(
                    &out.join(format!("{name}.png")),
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
                let _ = write!(
                    report,
                    "Assembly metrics of the same merges, SCD / PA / CA (see `crate::bench::assembly`):\n\n{}\n",
                    markdown_table(x_name, &names, &summary, &assembly_cell)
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
                for (name, model) in ablated {
                    methods.push(method(name, Some(model), base.clone()));
                }
                if let Some(g) = global {
                    methods.push(method(
                        "global DAE",
                        Some(g as &(dyn CompositionModel + Sync)),
                        one_pass.clone(),
                    ));
                    methods.push(method(
                        "global DAE, iterated",
                        Some(g),
                        crate::compose::baseline::GlobalDae::options(&base),
                    ));
                }
                let settings = vec![(0.0, plan.fixed_setting(Flex::Exact))];
                let ts = trials(&shapes, &suite, opts.cases, &settings);
                tracing::info!("iterations: {} trials x {} methods", ts.len(), methods.len());
                let (records, failures) = run_trials(&methods, &shapes, &ts, opts.seed, progress);
                let names: Vec<String> = methods.iter().map(|m| m.name.clone()).collect();
                let summary = summarize(&names, &records, &failures);
                write_tables(out, "iterations", &summary, &records)?;
                if opts.save_shapes {
                    save_shapes(&out.join("shapes").join("iterations"), &records)?;
                }
                plot_iterations(
                    &out.join("iterations.png"),
                    &format!(
                        "StructMerge: merge error per iteration (noise {}, distance {})",
                        plan.fixed_noise, plan.fixed_distance
                    ),
                    &summary,
                )?;
                let _ = write!(
                    report,
                    "## Full method, ablations and baselines (noise {}, distance {})\n\n\
                     | method | merge error | std. error | output/input | SCD | PA | CA | seconds per merge |\n|---|---|---|---|---|---|---|---|\n",
                    plan.fixed_noise, plan.fixed_distance
                );
                for s in &summary {
                    let _ = writeln!(
                        report,
                        "| {} | {:.4} | {:.4} | {:.3} | {:.5} | {:.3} | {:.3} | {:.3} |",
                        s.method,
                        s.output_error,
                        s.output_error_se,
                        s.ratio,
                        s.scd,
                        s.part_accuracy,
                        s.connectivity_accuracy,
                        s.seconds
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
                    let ts = trials(&shapes, &suite, opts.cases, &settings);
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
                    tracing::info!(
                        "flexible {}: {} trials x {} thresholds",
                        flex.name(),
                        ts.len(),
                        plan.etas.len()
                    );
                    let (records, failures) = run_trials(&methods, &shapes, &ts, opts.seed, progress);
                    let ns: Vec<String> = methods.iter().map(|m| m.name.clone()).collect();
                    if opts.save_shapes {
                        let dir = out.join("shapes").join("flexible").join(slug(&flex.name()));
                        save_shapes(&dir, &records)?;
                    }
                    all_summary.extend(summarize(&ns, &records, &failures));
                    all_records.extend(records);
                    names.extend(ns);
                }
                write_tables(out, "flexible", &all_summary, &all_records)?;
                // One group per corruption, one bar per threshold (and the input).
                let mut chart = crate::plot::BarChart::new("Flexible composition: structure restored");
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
                    chart.series.push(crate::plot::BarSeries::new(name, values));
                }
                chart.save_png(&out.join("flexible.png"))?;
                let _ = write!(
                    report,
                    "## Flexible composition (noise {}, distance {})\n\n\
                     A part is left out (`missing`) or duplicated with a 3% shift (`redundant`); `lowest` is\n\
                     the part reaching lowest (a leg), `highest` the one reaching highest (the back).\n\n\
                     *restored*: the truth's box count, every kept part still there and a missing part put back\n\
                     in its slot (within {:.0}% of the diagonal, in the output's own frame; see\n\
                     `bench::merge::structure_restored`).\n\n\
                     | case | eta_T | restored | box count restored | merge error | SCD | PA | CA | parts added | parts removed |\n|---|---|---|---|---|---|---|---|---|---|\n",
                    plan.fixed_noise,
                    plan.fixed_distance,
                    100.0 * crate::bench::merge::SLOT_TOLERANCE
                );
                for s in &all_summary {
                    let rs: Vec<_> = all_records.iter().filter(|r| r.method == s.method).collect();
                    let n = rs.len().max(1) as f64;
                    let added = rs.iter().map(|r| r.outcome.parts_added as f64).sum::<f64>() / n;
                    let removed = rs.iter().map(|r| r.outcome.parts_removed as f64).sum::<f64>() / n;
                    let (case, eta) = s.method.rsplit_once(' ').unwrap_or((&s.method, ""));
                    let _ = writeln!(
                        report,
                        "| {case} | {} | {:.1}% | {:.1}% | {:.4} | {:.5} | {:.3} | {:.3} | {added:.2} | {removed:.2} |",
                        eta.trim_start_matches("eta="),
                        100.0 * s.restored,
                        100.0 * s.count_restored,
                        s.output_error,
                        s.scd,
                        s.part_accuracy,
                        s.connectivity_accuracy
                    );
                }
                report.push('\n');
            }
        }
        tracing::info!("  done in {:.1} s", te.elapsed().as_secs_f64());
    }
    let _ = writeln!(
        report,
        "Wall time {:.1} s on {} threads.",
        t0.elapsed().as_secs_f64(),
        rayon::current_num_threads()
    );
    crate::error::write_file(out.join("results.md"), report.as_bytes())?;
    Ok(report)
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

fn assembly_cell(s: &Summary) -> String {
    format!(
        "{:.5} / {:.3} / {:.3}",
        s.scd, s.part_accuracy, s.connectivity_accuracy
    )
}

/// A method or case name as a folder name: lower case, runs of other characters as `_`.
pub fn slug(name: &str) -> String {
    let mut out = String::new();
    for c in name.chars() {
        if c.is_ascii_alphanumeric() || c == '.' {
            out.push(c.to_ascii_lowercase());
        } else if !out.ends_with('_') {
            out.push('_');
        }
    }
    out.trim_matches('_').to_string()
}

/// Writes each record's output as `<dir>/<method>/x<x>/<trial>.json` and its truth as
/// `<dir>/truth/<trial>.json` (trial numbers zero-padded to 5 digits), so that
/// `scores eval --pred <dir>/<method>/x<x> --truth <dir>/truth` scores the same merges the
/// tables sum up.
pub fn save_shapes(dir: &Path, records: &[super::experiment::Record]) -> Result<()> {
    for r in records {
        let name = format!("{:05}.json", r.trial);
        let method_dir = dir.join(slug(&r.method)).join(format!("x{}", r.x));
        std::fs::create_dir_all(&method_dir).map_err(|e| Error::io(&method_dir, e))?;
        crate::io::save_shape(&r.outcome.output_shape, method_dir.join(&name))?;
        let truth = dir.join("truth").join(&name);
        if !truth.exists() {
            std::fs::create_dir_all(dir.join("truth")).map_err(|e| Error::io(dir.join("truth"), e))?;
            crate::io::save_shape(&r.outcome.truth_shape, truth)?;
        }
    }
    Ok(())
}

fn cell(s: &Summary) -> String {
    format!("{:.4} ({:.2})", s.output_error, s.ratio)
}
