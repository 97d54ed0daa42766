//! The StructMerge experiments (paper, "Evaluation"): merge error against noise, against the
//! distance between the groups, against the iteration for the full method and its ablations,
//! and flexible composition (a missing or redundant part) for several re-synthesis thresholds.
//! Trials run in parallel across cores; every method sees exactly the same inputs.

use super::merge::{prepare, run_method, Flex, Outcome, Pick, Setting};
use super::structmerge::{Case, Suite};
use crate::compose::optimize::{ComposeOptions, CompositionModel};
use crate::error::{write_file, Result};
use crate::plot::{BarChart, BarSeries, LineChart, Series};
use crate::structure::Shape;
use indicatif::{ProgressBar, ProgressStyle};
use rayon::prelude::*;
use serde::Serialize;
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;

/// A way of merging: a model (none = the unadjusted input) and composition options.
pub struct Method<'a> {
    /// Name in records, tables and chart legends.
    pub name: String,
    /// The model composing; `None` scores the input unadjusted (the baseline).
    pub model: Option<&'a (dyn CompositionModel + Sync)>,
    /// Composition settings; [`run`] replaces the seed per trial.
    pub options: ComposeOptions,
}

/// One input to merge: a shape of the set, a partition of its parts, a corruption, and the
/// experiment's x value it belongs to.
#[derive(Debug, Clone)]
pub struct Trial {
    /// Index of the shape in the shapes given to [`trials`].
    pub shape: usize,
    /// The partition of the shape's parts into two groups.
    pub case: Case,
    /// The corruption applied.
    pub setting: Setting,
    /// The experiment's x value (a noise level, a distance, ...) the trial is summarised under.
    pub x: f64,
}

/// The record of one method on one trial.
#[derive(Debug, Clone, Serialize)]
pub struct Record {
    /// [`Method::name`].
    pub method: String,
    /// [`Trial::x`].
    pub x: f64,
    /// Id of the shape.
    pub shape: String,
    /// Index of the trial in the list run.
    pub trial: usize,
    /// The corruption applied.
    pub setting: Setting,
    /// Scores of input and output, and the run's bookkeeping.
    #[serde(flatten)]
    pub outcome: Outcome,
    /// The output has exactly the truth's number of boxes.
    pub count_restored: bool,
}

/// Mean results of a method at one x value.
#[derive(Debug, Clone, Serialize)]
pub struct Summary {
    /// [`Method::name`].
    pub method: String,
    /// [`Trial::x`].
    pub x: f64,
    /// Trials that ran (failed ones are left out of the means).
    pub trials: usize,
    /// Trials that failed with an error.
    pub failed: usize,
    /// Mean merge error of the input ([`crate::bench::merge::MergeScore::error`]).
    pub input_error: f64,
    /// Mean merge error of the output.
    pub output_error: f64,
    /// Standard error of the mean output error.
    pub output_error_se: f64,
    /// Mean of output error / input error over trials with a non-zero input error.
    pub ratio: f64,
    /// Share of trials (0..=1) whose output has exactly the truth's number of boxes.
    pub count_restored: f64,
    /// Share of trials whose structure came back ([`crate::bench::merge::structure_restored`]).
    pub restored: f64,
    /// Mean seconds per trial.
    pub seconds: f64,
    /// Mean shape Chamfer distance of the output ([`crate::bench::assembly`]).
    pub scd: f64,
    /// Mean box Chamfer distance of the output.
    pub box_chamfer: f64,
    /// Mean part accuracy of the output.
    pub part_accuracy: f64,
    /// Mean connectivity accuracy of the output, over trials whose truth has contacts.
    pub connectivity_accuracy: f64,
    /// Mean merge error after each iteration (index 0 = the input); a trial that stopped early
    /// counts with its last value.
    pub per_iteration: Vec<f64>,
}

/// The trials of a suite: `cases_per_shape` partitions of each shape (the suite's first ones),
/// each under every setting.
pub fn trials(
    shapes: &[Shape],
    suite: &Suite,
    cases_per_shape: usize,
    settings: &[(f64, Setting)],
) -> Vec<Trial> {
    let index: BTreeMap<&str, usize> = shapes
        .iter()
        .enumerate()
        .map(|(i, s)| (s.id.as_str(), i))
        .collect();
    let mut per_shape: BTreeMap<usize, usize> = BTreeMap::new();
    let mut out = Vec::new();
    for case in &suite.cases {
        let Some(&si) = index.get(case.shape.as_str()) else {
            continue;
        };
        let n = per_shape.entry(si).or_default();
        if *n >= cases_per_shape {
            continue;
        }
        *n += 1;
        for (x, setting) in settings {
            out.push(Trial {
                shape: si,
                case: case.clone(),
                setting: *setting,
                x: *x,
            });
        }
    }
    out
}

/// Runs every method on every trial, in parallel. A trial that fails for a method (an error
/// from the model or the composition) is counted in [`Summary::failed`] and logged.
pub fn run(
    methods: &[Method],
    shapes: &[Shape],
    trials: &[Trial],
    seed: u64,
    progress: bool,
) -> (Vec<Record>, Vec<(String, f64, String)>) {
    let jobs: Vec<(usize, usize)> = (0..methods.len())
        .flat_map(|m| (0..trials.len()).map(move |t| (m, t)))
        .collect();
    let bar = if progress {
        ProgressBar::new(jobs.len() as u64)
    } else {
        ProgressBar::hidden()
    };
    bar.set_style(
        ProgressStyle::with_template("{elapsed_precise} {bar:40} {pos}/{len} merges ({eta} left)")
            .expect("valid template"),
    );
    let results: Vec<std::result::Result<Record, (String, f64, String)>> = jobs
        .par_iter()
        .map(|&(m, t)| {
            let method = &methods[m];
            let trial = &trials[t];
            let shape = &shapes[trial.shape];
            let outcome = prepare(shape, &trial.case, &trial.setting, seed).and_then(|p| {
                let mut opts = method.options.clone();
                opts.seed = seed ^ (t as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15);
                run_method(&p, method.model.map(|m| m as &dyn CompositionModel), &opts)
            });
            bar.inc(1);
            match outcome {
                Ok(outcome) => Ok(Record {
                    method: method.name.clone(),
                    x: trial.x,
                    shape: shape.id.clone(),
                    trial: t,
                    setting: trial.setting,
                    count_restored: outcome.output.output_boxes == outcome.output.truth_boxes,
                    outcome,
                }),
                Err(e) => Err((method.name.clone(), trial.x, format!("{}: {e}", shape.id))),
            }
        })
        .collect();
    bar.finish_and_clear();
    let mut records = Vec::new();
    let mut failures = Vec::new();
    for r in results {
        match r {
            Ok(r) => records.push(r),
            Err(f) => {
                tracing::warn!("{} at {}: {}", f.0, f.1, f.2);
                failures.push(f);
            }
        }
    }
    (records, failures)
}

/// Means per method and x value, methods in the order given.
pub fn summarize(methods: &[String], records: &[Record], failures: &[(String, f64, String)]) -> Vec<Summary> {
    let mut out = Vec::new();
    for name in methods {
        let mut xs: Vec<f64> = records
            .iter()
            .filter(|r| &r.method == name)
            .map(|r| r.x)
            .collect();
        xs.sort_by(f64::total_cmp);
        xs.dedup();
        for x in xs {
            let rs: Vec<&Record> = records.iter().filter(|r| &r.method == name && r.x == x).collect();
            let n = rs.len() as f64;
            let mean = |f: &dyn Fn(&Record) -> f64| rs.iter().map(|r| f(r)).sum::<f64>() / n;
            let output_error = mean(&|r| r.outcome.output.error);
            let var = rs
                .iter()
                .map(|r| (r.outcome.output.error - output_error).powi(2))
                .sum::<f64>()
                / (n - 1.0).max(1.0);
            let ratios: Vec<f64> = rs
                .iter()
                .filter(|r| r.outcome.input.error > 0.0)
                .map(|r| r.outcome.output.error / r.outcome.input.error)
                .collect();
            let len = rs
                .iter()
                .map(|r| r.outcome.per_iteration.len())
                .max()
                .unwrap_or(0);
            let per_iteration = (0..len)
                .map(|i| {
                    rs.iter()
                        .map(|r| {
                            let v = &r.outcome.per_iteration;
                            v.get(i).or(v.last()).copied().unwrap_or(0.0)
                        })
                        .sum::<f64>()
                        / n
                })
                .collect();
            out.push(Summary {
                method: name.clone(),
                x,
                trials: rs.len(),
                failed: failures.iter().filter(|f| &f.0 == name && f.1 == x).count(),
                input_error: mean(&|r| r.outcome.input.error),
                output_error,
                output_error_se: (var / n).sqrt(),
                ratio: if ratios.is_empty() {
                    f64::NAN
                } else {
                    ratios.iter().sum::<f64>() / ratios.len() as f64
                },
                count_restored: mean(&|r| r.count_restored as u8 as f64),
                restored: mean(&|r| r.outcome.restored as u8 as f64),
                seconds: mean(&|r| r.outcome.seconds),
                scd: mean(&|r| r.outcome.output_assembly.scd),
                box_chamfer: mean(&|r| r.outcome.output_assembly.box_chamfer),
                part_accuracy: mean(&|r| r.outcome.output_assembly.part_accuracy),
                connectivity_accuracy: mean_of(
                    rs.iter()
                        .filter_map(|r| r.outcome.output_assembly.connectivity_accuracy),
                ),
                per_iteration,
            });
        }
    }
    out
}

/// Mean of the values (NaN when there are none).
fn mean_of(values: impl Iterator<Item = f64>) -> f64 {
    let (sum, n) = values.fold((0.0, 0usize), |(s, n), v| (s + v, n + 1));
    if n == 0 {
        f64::NAN
    } else {
        sum / n as f64
    }
}

/// Writes `<name>.csv` (summary), `<name>_trials.csv` (every record) and `<name>.json`.
pub fn write_tables(dir: &Path, name: &str, summary: &[Summary], records: &[Record]) -> Result<()> {
    let mut s = String::from(
        "method,x,trials,failed,input_error,output_error,output_error_se,ratio,count_restored,restored,seconds,scd,box_chamfer,part_accuracy,connectivity_accuracy\n",
    );
    for r in summary {
        let _ = writeln!(
            s,
            "{},{},{},{},{:.6},{:.6},{:.6},{:.4},{:.4},{:.4},{:.4},{:.6},{:.6},{:.4},{:.4}",
            r.method,
            r.x,
            r.trials,
            r.failed,
            r.input_error,
            r.output_error,
            r.output_error_se,
            r.ratio,
            r.count_restored,
            r.restored,
            r.seconds,
            r.scd,
            r.box_chamfer,
            r.part_accuracy,
            r.connectivity_accuracy
        );
    }
    write_file(dir.join(format!("{name}.csv")), s.as_bytes())?;
    let mut t = String::from(
        "method,x,shape,trial,noise,distance,flex,input_error,output_error,truth_boxes,input_boxes,output_boxes,missing,extra,added,removed,restored,seconds,scd,box_chamfer,part_accuracy,connectivity_accuracy\n",
    );
    for r in records {
        let o = &r.outcome;
        let a = &o.output_assembly;
        let _ = writeln!(
            t,
            "{},{},{},{},{},{},{},{:.6},{:.6},{},{},{},{},{},{},{},{},{:.4},{:.6},{:.6},{:.4},{}",
            r.method,
            r.x,
            r.shape,
            r.trial,
            r.setting.noise,
            r.setting.distance,
            r.setting.flex.name(),
            o.input.error,
            o.output.error,
            o.output.truth_boxes,
            o.input.output_boxes,
            o.output.output_boxes,
            o.output.missing,
            o.output.extra,
            o.parts_added,
            o.parts_removed,
            o.restored,
            o.seconds,
            a.scd,
            a.box_chamfer,
            a.part_accuracy,
            a.connectivity_accuracy
                .map_or(String::new(), |c| format!("{c:.4}"))
        );
    }
    write_file(dir.join(format!("{name}_trials.csv")), t.as_bytes())?;
    write_file(
        dir.join(format!("{name}.json")),
        serde_json::to_string_pretty(summary)
            .expect("serialises")
            .as_bytes(),
    )
}

/// The series of a method: the input dashed grey, the global baseline in dark grey (dashed
/// when iterated), so the eight palette colours suffice for SCORES and its ablations.
fn method_series(name: &str, points: Vec<(f64, f64)>) -> Series {
    let s = Series::new(name.to_string(), points);
    if name == "input" {
        s.color([150, 150, 150]).dashed()
    } else if name.starts_with("global DAE") {
        let s = s.color([90, 60, 30]);
        if name.contains("iterated") {
            s.dashed()
        } else {
            s
        }
    } else {
        s
    }
}

/// Line chart of mean output error against x, one series per method.
pub fn plot_against_x(
    path: &Path,
    title: &str,
    x_label: &str,
    methods: &[String],
    summary: &[Summary],
) -> Result<()> {
    let mut chart = LineChart::new(title);
    chart.x_label = x_label.into();
    chart.y_label = "mean merge error".into();
    for m in methods {
        let pts: Vec<(f64, f64)> = summary
            .iter()
            .filter(|s| &s.method == m)
            .map(|s| (s.x, s.output_error))
            .collect();
        if !pts.is_empty() {
            chart.series.push(method_series(m, pts));
        }
    }
    chart.save_png(path)
}

/// Line chart of mean merge error against the iteration, one series per method (x = the one
/// setting of the experiment).
pub fn plot_iterations(path: &Path, title: &str, summary: &[Summary]) -> Result<()> {
    let mut chart = LineChart::new(title);
    chart.x_label = "iteration".into();
    chart.y_label = "mean merge error".into();
    for s in summary {
        let pts = s
            .per_iteration
            .iter()
            .enumerate()
            .map(|(i, &e)| (i as f64, e))
            .collect();
        chart.series.push(method_series(&s.method, pts));
    }
    chart.save_png(path)
}

/// Grouped bars: one group per x value, one bar per method.
pub fn plot_bars(
    path: &Path,
    title: &str,
    y_label: &str,
    methods: &[String],
    summary: &[Summary],
    value: &dyn Fn(&Summary) -> f64,
) -> Result<()> {
    let mut xs: Vec<f64> = summary.iter().map(|s| s.x).collect();
    xs.sort_by(f64::total_cmp);
    xs.dedup();
    let mut chart = BarChart::new(title);
    chart.y_label = y_label.into();
    chart.categories = xs.iter().map(|x| format!("{x}")).collect();
    for m in methods {
        let values = xs
            .iter()
            .map(|x| {
                summary
                    .iter()
                    .find(|s| &s.method == m && s.x == *x)
                    .map_or(0.0, value)
            })
            .collect();
        chart.series.push(BarSeries::new(m.clone(), values));
    }
    chart.save_png(path)
}

/// A markdown table: one row per method, one column per x value, cells "output (ratio)".
pub fn markdown_table(
    x_name: &str,
    methods: &[String],
    summary: &[Summary],
    cell: &dyn Fn(&Summary) -> String,
) -> String {
    let mut xs: Vec<f64> = summary.iter().map(|s| s.x).collect();
    xs.sort_by(f64::total_cmp);
    xs.dedup();
    let mut s = format!("| method \\ {x_name} |");
    for x in &xs {
        let _ = write!(s, " {x} |");
    }
    s.push_str("\n|---|");
    for _ in &xs {
        s.push_str("---|");
    }
    s.push('\n');
    for m in methods {
        let _ = write!(s, "| {m} |");
        for x in &xs {
            match summary.iter().find(|r| &r.method == m && r.x == *x) {
                Some(r) => {
                    let _ = write!(s, " {} |", cell(r));
                }
                None => s.push_str(" - |"),
            }
        }
        s.push('\n');
    }
    s
}

/// The settings of the four experiments.
#[derive(Debug, Clone)]
pub struct Plan {
    /// Noise levels of the noise experiment, relative to the shape diagonal.
    pub noise_levels: Vec<f64>,
    /// Distances of the distance experiment, relative to the shape diagonal.
    pub distances: Vec<f64>,
    /// Noise of the distance, iteration and flexible experiments.
    pub fixed_noise: f64,
    /// Distance of the noise, iteration and flexible experiments.
    pub fixed_distance: f64,
    /// Re-synthesis thresholds (`eta_threshold`) of the flexible experiment, one method each.
    pub etas: Vec<f64>,
    /// Corruptions of the flexible experiment, each run with every threshold.
    pub flex_cases: Vec<Flex>,
}

impl Default for Plan {
    fn default() -> Self {
        Plan {
            noise_levels: vec![0.0, 0.025, 0.05, 0.1, 0.15, 0.2],
            distances: vec![0.0, 0.1, 0.2, 0.4, 0.6, 0.8, 1.0],
            fixed_noise: 0.05,
            fixed_distance: 0.2,
            etas: vec![1.0, 0.9, 0.7, 0.5],
            flex_cases: vec![
                Flex::Exact,
                Flex::Missing(Pick::Lowest),
                Flex::Missing(Pick::Random),
                Flex::Redundant(Pick::Highest),
                Flex::Redundant(Pick::Random),
            ],
        }
    }
}

impl Plan {
    /// Settings of the noise experiment: x = each noise level, at the fixed distance, exact.
    pub fn noise_settings(&self) -> Vec<(f64, Setting)> {
        self.noise_levels
            .iter()
            .map(|&n| {
                (
                    n,
                    Setting {
                        noise: n,
                        distance: self.fixed_distance,
                        flex: Flex::Exact,
                    },
                )
            })
            .collect()
    }

    /// Settings of the distance experiment: x = each distance, at the fixed noise, exact.
    pub fn distance_settings(&self) -> Vec<(f64, Setting)> {
        self.distances
            .iter()
            .map(|&d| {
                (
                    d,
                    Setting {
                        noise: self.fixed_noise,
                        distance: d,
                        flex: Flex::Exact,
                    },
                )
            })
            .collect()
    }

    /// The fixed noise and distance with the given corruption.
    pub fn fixed_setting(&self, flex: Flex) -> Setting {
        Setting {
            noise: self.fixed_noise,
            distance: self.fixed_distance,
            flex,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::compose::optimize::{Adjustment, Substructure};
    use crate::compose::resample::NodeScorer;
    use crate::geom::metrics::box_error;
    use crate::geom::Obb;
    use crate::structure::builder::{build_hierarchy, BuildOptions};
    use crate::structure::{synthetic, Hierarchy, NodeId, Part};

    /// Adjustment snaps every box to the nearest box of a reference set; the energy is the
    /// distance to it. A perfect denoiser for shapes made of those boxes.
    struct Snap {
        reference: Vec<Obb>,
    }

    impl Snap {
        fn nearest(&self, b: &Obb) -> Obb {
            *self
                .reference
                .iter()
                .min_by(|x, y| box_error(b, x).total_cmp(&box_error(b, y)))
                .unwrap()
        }
    }

    impl NodeScorer for Snap {
        fn node_errors(&self, boxes: &[Obb], hs: &[Hierarchy]) -> Result<Vec<Vec<f64>>> {
            Ok(hs
                .iter()
                .map(|h| {
                    (0..h.nodes.len())
                        .map(|id| {
                            h.leaf_parts(id)
                                .iter()
                                .map(|&p| box_error(&boxes[p], &self.nearest(&boxes[p])))
                                .sum()
                        })
                        .collect()
                })
                .collect())
        }
    }

    impl CompositionModel for Snap {
        fn adjust(&self, boxes: &[Obb], h: &Hierarchy) -> Result<Adjustment> {
            Ok(Adjustment {
                boxes: boxes.iter().map(|b| Some(self.nearest(b))).collect(),
                symmetries: vec![None; h.nodes.len()],
            })
        }
        fn synthesize(&self, _: &[Obb], _: &Hierarchy, _: NodeId) -> Result<Substructure> {
            Err(crate::error::Error::invalid("test", "no synthesis"))
        }
    }

    #[test]
    fn a_perfect_denoiser_beats_the_input_and_the_tables_say_so() {
        let shapes: Vec<Shape> = (0..3)
            .map(|i| {
                let boxes = synthetic::random_chair(i).boxes;
                let h = build_hierarchy(&boxes, &BuildOptions::default());
                let s = Shape::new(
                    format!("c{i}"),
                    boxes.into_iter().map(Part::from_obb).collect(),
                    Some(h),
                );
                // Centred, as composition places its sources, so the reference is the truth.
                let (lo, hi) = s.bounds();
                let c = (lo + hi) * 0.5;
                let mut s = s;
                for p in &mut s.parts {
                    p.obb.center -= c;
                }
                if let Some(h) = &mut s.hierarchy {
                    h.translate_groups(&|_| true, &-c);
                }
                s
            })
            .collect();
        let reference: Vec<Obb> = shapes.iter().flat_map(|s| s.boxes()).collect();
        let suite = Suite::generate(shapes.iter().map(|s| (s.id.as_str(), s.parts.len())), 0);
        let plan = Plan {
            noise_levels: vec![0.0, 0.01],
            fixed_distance: 0.0,
            ..Plan::default()
        };
        let trials = trials(&shapes, &suite, 2, &plan.noise_settings());
        assert_eq!(trials.len(), 3 * 2 * 2);
        let snap = Snap { reference };
        // The test shapes' boxes stand apart: the prior alone judges them.
        let opts = ComposeOptions {
            iterations: 3,
            eta_threshold: 1.0,
            energy: crate::compose::energy::EnergyWeights::prior_only(),
            ..ComposeOptions::default()
        };
        let methods = vec![
            Method {
                name: "input".into(),
                model: None,
                options: opts.clone(),
            },
            Method {
                name: "snap".into(),
                model: Some(&snap),
                options: opts,
            },
        ];
        let (records, failures) = run(&methods, &shapes, &trials, 7, false);
        assert!(failures.is_empty(), "{failures:?}");
        assert_eq!(records.len(), 24);
        let names: Vec<String> = methods.iter().map(|m| m.name.clone()).collect();
        let summary = summarize(&names, &records, &failures);
        assert_eq!(summary.len(), 4);
        let at = |m: &str, x: f64| summary.iter().find(|s| s.method == m && s.x == x).unwrap();
        // Clean input: nothing to undo. Small noise: the snapping model puts every box back.
        assert_eq!(at("input", 0.0).output_error, 0.0);
        assert!(at("input", 0.01).output_error > 0.0);
        assert!(at("snap", 0.01).output_error < 1e-9, "{:?}", at("snap", 0.01));
        assert_eq!(at("snap", 0.01).count_restored, 1.0);
        assert_eq!(at("input", 0.01).per_iteration.len(), 4);
        let table = markdown_table("noise", &names, &summary, &|s| format!("{:.3}", s.output_error));
        assert!(table.contains("| input |") && table.contains("| snap |"));
        let dir = tempfile::tempdir().unwrap();
        write_tables(dir.path(), "noise", &summary, &records).unwrap();
        let csv = std::fs::read_to_string(dir.path().join("noise_trials.csv")).unwrap();
        assert_eq!(csv.lines().count(), 25);
    }
}
