//! Cross-shape merges: the upper parts of one shape with the lower parts of another, composed,
//! and the [`Scorecard`] of the input and of the output. There is no ground truth for such
//! merges, so the question is only whether composition makes them more plausible: fewer
//! floating parts, less interpenetration, more symmetric, standing.
//!
//! The split is a horizontal plane (y up): parts whose box centre lies at or above it are
//! "upper" (back, seat, arms), the rest "lower" (legs, stretchers, base). Input A gives its
//! upper parts, B its lower parts; [`assemble`] centres each source's whole-shape bounds at
//! the origin, so B's base lands roughly where A's was.

use super::assembly::{box_assembly_scores, AssemblyOptions, AssemblyScores};
use super::scorecard::{Scorecard, ScorecardOptions};
use crate::compose::compose_assembly;
use crate::compose::init::{assemble, Source};
use crate::compose::optimize::{ComposeOptions, CompositionModel};
use crate::error::{Error, Result};
use crate::geom::Vec3;
use crate::plot::{BarChart, BarSeries};
use crate::render::{part_colors, render_items, ColorBy, RenderItem, RenderOptions, RgbImage, View};
use crate::structure::Shape;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::Serialize;
use std::collections::BTreeSet;
use std::time::Instant;

/// Where the cutting plane lies.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum CutRule {
    /// At the centre height of the seat: the part with the largest horizontal footprint among
    /// those whose bounds are thinnest vertically (the median rule when there is none).
    Seat,
    /// At the median of the part centre heights (as `scores demo` does).
    Median,
}

/// Height of the cutting plane of a shape (`None` for a shape without parts).
pub fn cut_height(shape: &Shape, rule: CutRule) -> Option<f64> {
    let centres: Vec<f64> = shape.parts.iter().map(|p| p.obb.center.y).collect();
    if centres.is_empty() {
        return None;
    }
    let median = || {
        let mut ys = centres.clone();
        ys.sort_by(f64::total_cmp);
        ys[ys.len() / 2]
    };
    match rule {
        CutRule::Median => Some(median()),
        CutRule::Seat => {
            let seat = shape
                .parts
                .iter()
                .filter_map(|p| {
                    let (lo, hi) = p.obb.aabb();
                    let e: Vec3 = hi - lo;
                    (e.y <= e.x && e.y <= e.z).then_some((e.x * e.z, p.obb.center.y))
                })
                .max_by(|a, b| a.0.total_cmp(&b.0));
            Some(seat.map_or_else(median, |(_, y)| y))
        }
    }
}

/// (upper, lower) part indices of a shape cut by `rule`.
pub fn split_parts(shape: &Shape, rule: CutRule) -> (Vec<usize>, Vec<usize>) {
    let Some(h) = cut_height(shape, rule) else {
        return (vec![], vec![]);
    };
    (0..shape.parts.len()).partition(|&i| shape.parts[i].obb.center.y >= h)
}

/// Settings of the cross-shape benchmark: which pairs, how they are cut, composed and scored.
#[derive(Debug, Clone)]
pub struct CrossOptions {
    /// Most pairs to draw (or shapes to compose in place).
    pub pairs: usize,
    /// Seed for drawing the pairs ([`pick_pairs`]).
    pub seed: u64,
    /// Where each shape is cut into upper and lower parts.
    pub cut: CutRule,
    /// Composition settings; each pair composes with `seed + pair index`.
    pub compose: ComposeOptions,
    /// Tolerances of the scorecards of input and output.
    pub scorecard: ScorecardOptions,
    /// Dock the composed boxes (the least-squares gap closing `scores compose` runs after the
    /// optimisation) before scoring the output; `None` scores the optimiser's boxes as they are.
    pub docking: Option<crate::transfer::docking::DockingOptions>,
    /// Attach the sources at their seams ([`crate::compose::attach`]), as `scores compose` does.
    pub attach: bool,
    /// Compose each shape's upper parts with its own lower parts, in place (the first `pairs`
    /// shapes): a real shape should come back as it was.
    pub in_place: bool,
}

impl Default for CrossOptions {
    fn default() -> Self {
        CrossOptions {
            pairs: 100,
            seed: 0,
            cut: CutRule::Seat,
            compose: ComposeOptions::default(),
            scorecard: ScorecardOptions::default(),
            docking: None,
            attach: true,
            in_place: false,
        }
    }
}

/// One merge to make: the upper parts of shape `a` with the lower parts of shape `b`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct PairSpec {
    /// Index of shape A, which gives its upper parts.
    pub a: usize,
    /// Index of shape B, which gives its lower parts (equal to `a` in place).
    pub b: usize,
    /// Part indices of A at or above its cut.
    pub upper: Vec<usize>,
    /// Part indices of B below its cut.
    pub lower: Vec<usize>,
}

/// Draws up to `pairs` distinct ordered pairs of different shapes (seeded) whose cut gives A
/// some upper parts and B some lower parts. Fewer come back only when the shapes do not allow
/// more. In place ([`CrossOptions::in_place`]): the first `pairs` shapes with both, each
/// paired with itself.
pub fn pick_pairs(shapes: &[Shape], opts: &CrossOptions) -> Vec<PairSpec> {
    let splits: Vec<(Vec<usize>, Vec<usize>)> = shapes.iter().map(|s| split_parts(s, opts.cut)).collect();
    if opts.in_place {
        return (0..shapes.len())
            .filter(|&i| !splits[i].0.is_empty() && !splits[i].1.is_empty())
            .take(opts.pairs)
            .map(|i| PairSpec {
                a: i,
                b: i,
                upper: splits[i].0.clone(),
                lower: splits[i].1.clone(),
            })
            .collect();
    }
    let uppers: Vec<usize> = (0..shapes.len()).filter(|&i| !splits[i].0.is_empty()).collect();
    let lowers: Vec<usize> = (0..shapes.len()).filter(|&i| !splits[i].1.is_empty()).collect();
    let possible = uppers.len() * lowers.len() - uppers.iter().filter(|i| lowers.contains(i)).count();
    let want = opts.pairs.min(possible);
    let mut rng = ChaCha8Rng::seed_from_u64(opts.seed);
    let mut seen = BTreeSet::new();
    let mut out = Vec::with_capacity(want);
    while out.len() < want {
        let a = uppers[rng.random_range(0..uppers.len())];
        let b = lowers[rng.random_range(0..lowers.len())];
        if a == b || !seen.insert((a, b)) {
            continue;
        }
        out.push(PairSpec {
            a,
            b,
            upper: splits[a].0.clone(),
            lower: splits[b].1.clone(),
        });
    }
    out
}

/// Scores and bookkeeping of one merge.
#[derive(Debug, Clone, Serialize)]
pub struct PairResult {
    /// Index of the pair in the list run; the composition seed is `compose.seed` plus it.
    pub pair: usize,
    /// Id of shape A (upper parts).
    pub shape_a: String,
    /// Id of shape B (lower parts); `#2` is appended when it is A itself.
    pub shape_b: String,
    /// Parts taken from A.
    pub upper_parts: usize,
    /// Parts taken from B.
    pub lower_parts: usize,
    /// Scorecard of the assembled input, before composition.
    pub input: Scorecard,
    /// Scorecard of the composed output (docked first when [`CrossOptions::docking`] is set).
    pub output: Scorecard,
    /// Composition energy of the assembled input.
    pub initial_energy: f64,
    /// Composition energy after the last iteration (`initial_energy` when none ran).
    pub final_energy: f64,
    /// Composition iterations run.
    pub iterations: usize,
    /// Parts synthesis added.
    pub added: usize,
    /// Parts synthesis removed.
    pub removed: usize,
    /// How far composition moved the kept input parts: the mean corner distance between each
    /// output part and the input part of the same provenance, relative to the input diagonal.
    pub part_shift: f64,
    /// Mean distance between the seam points and their targets before and after attaching
    /// the sources ([`crate::compose::attach::AttachReport`]), relative to the diagonal (0
    /// when the sources were not attached).
    pub seam_gap_before: f64,
    /// Seam gap after attaching, relative to the diagonal (see `seam_gap_before`).
    pub seam_gap_after: f64,
    /// Whether composition kept the attached placement (see [`crate::compose::attach::AttachReport::applied`]).
    pub attached: bool,
    /// Wall-clock time of the pair (assembly, composition, docking, scoring), in seconds.
    pub seconds: f64,
    /// How much composition changed the assembly: the output scored against its own input
    /// with the assembly metrics ([`crate::bench::assembly`]; parts matched by provenance).
    /// SCD 0 and PA 1 would mean nothing moved; CA below 1 means contacts of the input opened.
    pub change: AssemblyScores,
}

/// A merge with its shapes, for pictures and files.
#[derive(Debug, Clone)]
pub struct PairOutcome {
    /// Scores and bookkeeping.
    pub result: PairResult,
    /// The assembled input, id `pair<NNN>-input`.
    pub input: Shape,
    /// The composed (and, if asked, docked) output, id `pair<NNN>-output`.
    pub output: Shape,
}

/// Assembles, composes and scores one pair.
pub fn run_pair(
    model: &dyn CompositionModel,
    shapes: &[Shape],
    index: usize,
    spec: &PairSpec,
    opts: &CrossOptions,
) -> Result<PairOutcome> {
    let start = Instant::now();
    let (a, b) = (&shapes[spec.a], &shapes[spec.b]);
    let mut b_renamed;
    let b = if a.id == b.id {
        b_renamed = b.clone();
        b_renamed.id = format!("{}#2", b.id);
        &b_renamed
    } else {
        b
    };
    let sources = [
        Source {
            parts: Some(spec.upper.clone()),
            ..Source::whole(a)
        },
        Source {
            parts: Some(spec.lower.clone()),
            ..Source::whole(b)
        },
    ];
    let mut compose_opts = ComposeOptions {
        seed: opts.compose.seed.wrapping_add(index as u64),
        ..opts.compose.clone()
    };
    let seed = compose_opts.seed;
    let context = |e: Error| match e {
        Error::Invalid { context, message } => Error::invalid(
            format!(
                "pair {index} ({} parts {:?} + {} parts {:?}, composition seed {}): {context}",
                a.id, spec.upper, b.id, spec.lower, seed
            ),
            message,
        ),
        other => other,
    };
    let mut assembly = assemble(&sources).map_err(context)?;
    compose_opts.attach = opts.attach;
    assembly.shape.id = format!("pair{index:03}-input");
    assembly.shape.category = a.category.clone();
    let comp = compose_assembly(model, &assembly, &compose_opts).map_err(context)?;
    let input = assembly.shape;
    let mut output = comp.shape;
    output.id = format!("pair{index:03}-output");
    if let Some(d) = &opts.docking {
        let mut meshes = vec![None; output.parts.len()];
        crate::transfer::docking::dock(&mut output, &mut meshes, d, &|_, _| true);
    }
    let result = PairResult {
        pair: index,
        shape_a: a.id.clone(),
        shape_b: b.id.clone(),
        upper_parts: spec.upper.len(),
        lower_parts: spec.lower.len(),
        input: Scorecard::of(&input, &opts.scorecard).map_err(context)?,
        output: Scorecard::of(&output, &opts.scorecard).map_err(context)?,
        initial_energy: comp.initial_energy,
        final_energy: comp.log.last().map_or(comp.initial_energy, |l| l.energy),
        iterations: comp.log.len(),
        added: comp.added.len(),
        removed: comp.removed.len(),
        part_shift: part_shift(&input, &output),
        seam_gap_before: comp.attachment.as_ref().map_or(0.0, |a| a.residual_before),
        seam_gap_after: comp.attachment.as_ref().map_or(0.0, |a| a.residual_after),
        attached: comp.attachment.as_ref().is_some_and(|a| a.applied),
        seconds: 0.0,
        change: change_scores(&input, &output).map_err(context)?,
    };
    let result = PairResult {
        seconds: start.elapsed().as_secs_f64(),
        ..result
    };
    Ok(PairOutcome {
        result,
        input,
        output,
    })
}

/// The output scored against its input by the assembly metrics, parts matched by provenance
/// (both carry their source's provenance; the input is made the truth of its own parts).
pub fn change_scores(input: &Shape, output: &Shape) -> Result<AssemblyScores> {
    let key = |p: &crate::structure::Part| p.provenance.as_ref().map(|v| (v.shape.clone(), v.part));
    let index: std::collections::HashMap<_, usize> = input
        .parts
        .iter()
        .enumerate()
        .filter_map(|(i, p)| key(p).map(|k| (k, i)))
        .collect();
    let own = |shape: &Shape, map: &dyn Fn(usize, &crate::structure::Part) -> Option<usize>| {
        let mut s = shape.clone();
        s.id = "input".into();
        for (i, part) in s.parts.iter_mut().enumerate() {
            part.provenance = map(i, part).map(|k| crate::structure::Provenance {
                shape: "input".into(),
                part: k,
            });
        }
        s
    };
    let truth = own(input, &|i, _| Some(i));
    let out = own(output, &|_, p| key(p).and_then(|k| index.get(&k).copied()));
    box_assembly_scores(&out, &truth, &AssemblyOptions::default())
}

/// Mean corner distance between output parts and the input parts they came from (matched by
/// provenance), relative to the input's diagonal; 0 when no part is matched.
pub fn part_shift(input: &Shape, output: &Shape) -> f64 {
    let (mut sum, mut n) = (0.0, 0usize);
    for p in &output.parts {
        let Some(prov) = &p.provenance else { continue };
        let found = input.parts.iter().find(|q| q.provenance.as_ref() == Some(prov));
        if let Some(q) = found {
            sum += p.obb.corner_distance(&q.obb);
            n += 1;
        }
    }
    if n == 0 {
        0.0
    } else {
        sum / n as f64 / input.diagonal().max(1e-12)
    }
}

/// Runs every pair in parallel (rayon), calling `done` after each; results in pair order.
pub fn run_pairs(
    model: &(dyn CompositionModel + Sync),
    shapes: &[Shape],
    pairs: &[PairSpec],
    opts: &CrossOptions,
    done: &(dyn Fn() + Sync),
) -> Vec<Result<PairOutcome>> {
    pairs
        .par_iter()
        .enumerate()
        .map(|(i, spec)| {
            let r = run_pair(model, shapes, i, spec, opts);
            done();
            r
        })
        .collect()
}

/// Which way is better for a measure.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Better {
    /// Smaller values are better (errors, gaps, counts of faults).
    Lower,
    /// Larger values are better (standing, support margin).
    Higher,
}

/// One measure over all pairs: means (and standard errors of the means) for input and output,
/// and the fractions of pairs where the output is better, worse, or the same.
#[derive(Debug, Clone, Serialize)]
pub struct MeasureSummary {
    /// Name of the measure, as listed by [`measures`].
    pub name: String,
    /// Which way is better.
    pub better: Better,
    /// Mean over the inputs (NaN when no pair ran).
    pub mean_input: f64,
    /// Mean over the outputs (NaN when no pair ran).
    pub mean_output: f64,
    /// Standard error of `mean_input` (0 for one pair).
    pub sem_input: f64,
    /// Standard error of `mean_output` (0 for one pair).
    pub sem_output: f64,
    /// Mean over the whole source shapes the pairs were drawn from: what real shapes score
    /// (NaN when not given).
    pub mean_sources: f64,
    /// Fraction of pairs (0..=1) where the output is better than the input.
    pub improved: f64,
    /// Fraction of pairs (0..=1) where the output is worse than the input.
    pub worse: f64,
    /// Fraction of pairs (0..=1) where the two are the same within tolerance.
    pub unchanged: f64,
}

/// `summary.json`.
#[derive(Debug, Clone, Serialize)]
pub struct CrossSummary {
    /// Pairs that ran and were scored.
    pub pairs: usize,
    /// Pairs that failed with an error.
    pub failed: usize,
    /// Cut rule used.
    pub cut: CutRule,
    /// Seed the pairs were drawn with.
    pub seed: u64,
    /// Scorecard contact tolerance, relative to the diagonal.
    pub contact_tolerance: f64,
    /// Scorecard ground tolerance, relative to the diagonal.
    pub ground_tolerance: f64,
    /// Wall-clock time of the whole run as given to [`summarize`], in seconds.
    pub seconds: f64,
    /// Mean composition energy (total VQ error) before and after.
    pub mean_initial_energy: f64,
    /// Mean [`PairResult::final_energy`].
    pub mean_final_energy: f64,
    /// Fraction of pairs where synthesis added or removed parts.
    pub resynthesized: f64,
    /// Mean [`PairResult::part_shift`].
    pub mean_part_shift: f64,
    /// Fraction of pairs whose attached placement composition kept.
    pub attached: f64,
    /// Mean SCD of the output against its input ([`PairResult::change`]).
    pub mean_change_scd: f64,
    /// Mean part accuracy of the output against its input.
    pub mean_change_part_accuracy: f64,
    /// Mean connectivity accuracy of the output against its input (pairs with contacts).
    pub mean_change_connectivity: f64,
    /// One summary per measure of [`measures`], in that order.
    pub measures: Vec<MeasureSummary>,
}

/// A summarised measure: its name, which way is better, and how to read it from a scorecard.
pub type Measure = (&'static str, Better, fn(&Scorecard) -> f64);

/// The measures summarised, with how to read each from a scorecard. Booleans count as 0/1.
pub fn measures() -> Vec<Measure> {
    vec![
        ("floating_boxes", Better::Lower, |s| s.floating_boxes as f64),
        ("has_floating", Better::Lower, |s| {
            f64::from(u8::from(s.floating_boxes > 0))
        }),
        ("components", Better::Lower, |s| s.components as f64),
        ("connection_gap", Better::Lower, |s| s.connection_gap),
        ("interpenetration", Better::Lower, |s| s.interpenetration),
        ("overlapping_pairs", Better::Lower, |s| s.overlapping_pairs as f64),
        ("bilateral_symmetry_error", Better::Lower, |s| {
            s.bilateral_symmetry_error
        }),
        ("symmetry_copy_error", Better::Lower, |s| s.symmetry_copy_error),
        ("stands", Better::Higher, |s| f64::from(u8::from(s.stands))),
        ("support_margin", Better::Higher, |s| s.support_margin),
    ]
}

fn mean_sem(v: &[f64]) -> (f64, f64) {
    let n = v.len() as f64;
    if v.is_empty() {
        return (f64::NAN, f64::NAN);
    }
    let m = v.iter().sum::<f64>() / n;
    let var = if v.len() > 1 {
        v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1.0)
    } else {
        0.0
    };
    (m, (var / n).sqrt())
}

/// Means and improvement fractions over the pairs that ran, with the mean scores of the source
/// shapes themselves (`sources`, may be empty) for reference. Differences within 1e-9
/// (relative to the larger magnitude, at least 1e-12 absolute) count as unchanged.
pub fn summarize(
    results: &[PairResult],
    sources: &[Scorecard],
    failed: usize,
    opts: &CrossOptions,
    seconds: f64,
) -> CrossSummary {
    let n = results.len().max(1) as f64;
    let measures = measures()
        .into_iter()
        .map(|(name, better, get)| {
            let ins: Vec<f64> = results.iter().map(|r| get(&r.input)).collect();
            let outs: Vec<f64> = results.iter().map(|r| get(&r.output)).collect();
            let (mut improved, mut worse) = (0usize, 0usize);
            for (&i, &o) in ins.iter().zip(&outs) {
                let tol = (1e-9 * i.abs().max(o.abs())).max(1e-12);
                let gain = match better {
                    Better::Lower => i - o,
                    Better::Higher => o - i,
                };
                if gain > tol {
                    improved += 1;
                } else if gain < -tol {
                    worse += 1;
                }
            }
            let (mean_input, sem_input) = mean_sem(&ins);
            let (mean_output, sem_output) = mean_sem(&outs);
            let refs: Vec<f64> = sources.iter().map(get).collect();
            MeasureSummary {
                name: name.to_string(),
                better,
                mean_input,
                mean_output,
                sem_input,
                sem_output,
                mean_sources: mean_sem(&refs).0,
                improved: improved as f64 / n,
                worse: worse as f64 / n,
                unchanged: (results.len() - improved - worse) as f64 / n,
            }
        })
        .collect();
    CrossSummary {
        pairs: results.len(),
        failed,
        cut: opts.cut,
        seed: opts.seed,
        contact_tolerance: opts.scorecard.contact_tolerance,
        ground_tolerance: opts.scorecard.ground_tolerance,
        seconds,
        mean_initial_energy: mean_sem(&results.iter().map(|r| r.initial_energy).collect::<Vec<_>>()).0,
        mean_final_energy: mean_sem(&results.iter().map(|r| r.final_energy).collect::<Vec<_>>()).0,
        resynthesized: results.iter().filter(|r| r.added + r.removed > 0).count() as f64 / n,
        mean_part_shift: mean_sem(&results.iter().map(|r| r.part_shift).collect::<Vec<_>>()).0,
        attached: results.iter().filter(|r| r.attached).count() as f64 / n,
        mean_change_scd: mean_sem(&results.iter().map(|r| r.change.scd).collect::<Vec<_>>()).0,
        mean_change_part_accuracy: mean_sem(
            &results.iter().map(|r| r.change.part_accuracy).collect::<Vec<_>>(),
        )
        .0,
        mean_change_connectivity: mean_sem(
            &results
                .iter()
                .filter_map(|r| r.change.connectivity_accuracy)
                .collect::<Vec<_>>(),
        )
        .0,
        measures,
    }
}

/// One CSV row per pair: ids, part counts, energy, and every scorecard field for the input
/// (`in_*`) and the output (`out_*`).
pub fn to_csv(results: &[PairResult]) -> String {
    let mut out = String::from(
        "pair,shape_a,shape_b,upper_parts,lower_parts,initial_energy,final_energy,iterations,added,removed,part_shift,seam_gap_before,seam_gap_after,attached,seconds,change_scd,change_part_accuracy,change_connectivity",
    );
    for side in ["in", "out"] {
        for f in Scorecard::CSV_FIELDS {
            out.push_str(&format!(",{side}_{f}"));
        }
    }
    out.push('\n');
    for r in results {
        out.push_str(&format!(
            "{},{},{},{},{},{:.6},{:.6},{},{},{},{:.6},{:.6},{:.6},{},{:.3},{:.6},{:.4},{},{},{}\n",
            r.pair,
            r.shape_a,
            r.shape_b,
            r.upper_parts,
            r.lower_parts,
            r.initial_energy,
            r.final_energy,
            r.iterations,
            r.added,
            r.removed,
            r.part_shift,
            r.seam_gap_before,
            r.seam_gap_after,
            u8::from(r.attached),
            r.seconds,
            r.change.scd,
            r.change.part_accuracy,
            r.change
                .connectivity_accuracy
                .map_or(String::new(), |c| format!("{c:.4}")),
            r.input.csv_row(),
            r.output.csv_row()
        ));
    }
    out
}

/// One CSV row per source shape: its id and scorecard.
pub fn sources_csv(shapes: &[Shape], cards: &[Scorecard]) -> String {
    let mut out = format!("shape,{}\n", Scorecard::CSV_FIELDS.join(","));
    for (s, c) in shapes.iter().zip(cards) {
        out.push_str(&format!("{},{}\n", s.id, c.csv_row()));
    }
    out
}

/// Input-vs-output bar charts (means ± standard error, and the source shapes' means), one
/// panel per concern, in a 2 x 2 grid.
pub fn summary_chart(summary: &CrossSummary) -> Result<RgbImage> {
    let get = |name: &str| summary.measures.iter().find(|m| m.name == name);
    let panels: [(&str, &[(&str, &str)]); 4] = [
        (
            "Connectivity",
            &[
                ("floating_boxes", "floating boxes"),
                ("has_floating", "pairs with floating"),
                ("connection_gap", "gap / diagonal"),
            ],
        ),
        (
            "Interpenetration",
            &[("interpenetration", "overlap volume / total volume")],
        ),
        (
            "Symmetry",
            &[
                ("bilateral_symmetry_error", "bilateral error / diag"),
                ("symmetry_copy_error", "copy error / diag"),
            ],
        ),
        (
            "Support",
            &[
                ("stands", "fraction standing"),
                ("support_margin", "margin / diag"),
            ],
        ),
    ];
    let (w, h) = (640u32, 420u32);
    let mut out = RgbImage::filled(2 * w, 2 * h, [255, 255, 255]);
    for (k, (title, items)) in panels.iter().enumerate() {
        let found: Vec<(&MeasureSummary, &str)> = items
            .iter()
            .filter_map(|(n, label)| get(n).map(|m| (m, *label)))
            .collect();
        let mut chart = BarChart::new(format!("{title} ({} pairs)", summary.pairs));
        chart.size = (w, h);
        chart.categories = found.iter().map(|(_, l)| l.to_string()).collect();
        chart.series = vec![
            BarSeries::new("input", found.iter().map(|(m, _)| m.mean_input).collect())
                .errors(found.iter().map(|(m, _)| m.sem_input).collect()),
            BarSeries::new("composed", found.iter().map(|(m, _)| m.mean_output).collect())
                .errors(found.iter().map(|(m, _)| m.sem_output).collect()),
        ];
        if found.iter().any(|(m, _)| m.mean_sources.is_finite()) {
            chart.series.push(BarSeries::new(
                "whole source shapes",
                found.iter().map(|(m, _)| m.mean_sources).collect(),
            ));
        }
        let img = chart.render()?;
        out.blit(&img, (k as u32 % 2) * w, (k as u32 / 2) * h);
    }
    Ok(out)
}

/// Before/after pictures of some merges: for each, input above output in two views (shared
/// scale), coloured by source (A red, B green, synthesised parts blue);
/// merges side by side, `per_row` to a row.
pub fn picture_grid(outcomes: &[&PairOutcome], per_row: usize) -> Result<RgbImage> {
    if outcomes.is_empty() {
        return Err(Error::invalid("picture grid", "no merges to draw"));
    }
    let opts = RenderOptions::gallery(vec![View::ThreeQuarter, View::Front]);
    let tiles: Vec<RgbImage> = outcomes
        .iter()
        .map(|o| {
            let by = ColorBy::Provenance {
                sources: vec![o.result.shape_a.clone(), o.result.shape_b.clone()],
            };
            let mut before = RenderItem::new(&o.input, None);
            before.colors = Some(part_colors(&o.input, &by));
            before.caption = Some(format!(
                "#{} in: float {} ovl {:.3}",
                o.result.pair, o.result.input.floating_boxes, o.result.input.interpenetration
            ));
            let mut after = RenderItem::new(&o.output, None);
            after.colors = Some(part_colors(&o.output, &by));
            after.caption = Some(format!(
                "#{} out: float {} ovl {:.3}",
                o.result.pair, o.result.output.floating_boxes, o.result.output.interpenetration
            ));
            render_items(&[before, after], &opts)
        })
        .collect::<Result<_>>()?;
    Ok(crate::render::grid(&tiles, per_row).expect("outcomes is not empty"))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geom::Obb;
    use crate::structure::Part;

    fn chair(seat_y: f64) -> Shape {
        let b = |c: [f64; 3], l: [f64; 3]| Part::from_obb(Obb::axis_aligned(c.into(), l.into()));
        Shape::new(
            "c",
            vec![
                b([0.0, 0.8, -0.25], [0.5, 0.6, 0.05]),             // back
                b([0.0, seat_y, 0.0], [0.5, 0.05, 0.5]),            // seat
                b([-0.2, seat_y / 2.0, 0.2], [0.05, seat_y, 0.05]), // legs
                b([0.2, seat_y / 2.0, 0.2], [0.05, seat_y, 0.05]),
                b([0.0, 0.1, -0.2], [0.4, 0.03, 0.03]), // stretcher
            ],
            None,
        )
    }

    #[test]
    fn seat_cut_puts_the_seat_up_and_the_legs_down() {
        let c = chair(0.45);
        assert_eq!(cut_height(&c, CutRule::Seat), Some(0.45));
        assert_eq!(split_parts(&c, CutRule::Seat), (vec![0, 1], vec![2, 3, 4]));
        // The median of (0.8, 0.45, 0.225, 0.225, 0.1) is 0.225: legs go up with it.
        assert_eq!(split_parts(&c, CutRule::Median), (vec![0, 1, 2, 3], vec![4]));
    }

    #[test]
    fn pairs_are_seeded_distinct_and_complementary() {
        let shapes: Vec<Shape> = (0..6)
            .map(|i| {
                let mut s = chair(0.4 + 0.02 * i as f64);
                s.id = format!("c{i}");
                s
            })
            .collect();
        let opts = CrossOptions {
            pairs: 10,
            seed: 3,
            ..Default::default()
        };
        let p = pick_pairs(&shapes, &opts);
        assert_eq!(p.len(), 10);
        assert_eq!(p, pick_pairs(&shapes, &opts));
        let set: BTreeSet<(usize, usize)> = p.iter().map(|s| (s.a, s.b)).collect();
        assert_eq!(set.len(), 10);
        assert!(p
            .iter()
            .all(|s| s.a != s.b && s.upper == vec![0, 1] && s.lower == vec![2, 3, 4]));
        // Only 30 ordered pairs exist.
        let all = pick_pairs(&shapes, &CrossOptions { pairs: 1000, ..opts });
        assert_eq!(all.len(), 30);
    }
}
