//! Composition speed: fixed benchmark inputs (a 30-part composition, merges of 5 to 8 parts of
//! GRASS test chairs) and a profiler that splits each composition's time into its steps.
//!
//! The steps are timed from outside the optimisation loop: [`Timed`] wraps any
//! [`CompositionModel`] and times every call it delegates. A scoring call over several
//! hierarchies is a batch of hierarchy-inference candidates; a call over one hierarchy is an
//! energy evaluation (re-scoring: the start of each inference step, after adjustment and after
//! synthesis). The nearest-codebook search runs inside those calls and is read from
//! [`crate::model::timing`], so its share overlaps the others.

use crate::bench::structmerge::partitions;
use crate::compose::init::{assemble, Source};
use crate::compose::optimize::{compose, Adjustment, ComposeOptions, CompositionModel, Substructure};
use crate::compose::resample::NodeScorer;
use crate::error::{Error, Result};
use crate::geom::{Obb, Vec3};
use crate::io::dataset::{split_for, DatasetIndex, Split};
use crate::io::grass::GrassData;
use crate::model::timing;
use crate::structure::{synthetic, Hierarchy, NodeId, Part, Shape};
use serde::Serialize;
use std::cell::RefCell;
use std::path::Path;
use std::time::Instant;

/// Seconds spent in each step of a composition.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct StepTimes {
    /// Scoring batches of candidate hierarchies (hierarchy inference).
    pub scoring: f64,
    /// Local adjustment passes.
    pub adjustment: f64,
    /// Energy evaluations of a single hierarchy.
    pub rescoring: f64,
    /// Re-synthesis of substructures.
    pub synthesis: f64,
    /// Nearest-codebook search (inside the steps above).
    pub vq_search: f64,
    /// Everything else: candidate generation, applying adjustments, splicing.
    pub other: f64,
    /// Wall time of the whole composition.
    pub total: f64,
}

impl StepTimes {
    fn add(&mut self, o: &StepTimes) {
        self.scoring += o.scoring;
        self.adjustment += o.adjustment;
        self.rescoring += o.rescoring;
        self.synthesis += o.synthesis;
        self.vq_search += o.vq_search;
        self.other += o.other;
        self.total += o.total;
    }

    /// Each step as a fraction of the total time.
    pub fn shares(&self) -> StepTimes {
        let t = self.total.max(1e-12);
        StepTimes {
            scoring: self.scoring / t,
            adjustment: self.adjustment / t,
            rescoring: self.rescoring / t,
            synthesis: self.synthesis / t,
            vq_search: self.vq_search / t,
            other: self.other / t,
            total: 1.0,
        }
    }
}

/// Calls of each kind a composition made.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct CallCounts {
    /// Scoring calls over more than one hierarchy (batches of inference candidates).
    pub scoring_calls: usize,
    /// Hierarchies scored in those batches, summed.
    pub candidates_scored: usize,
    /// Calls to the model's local adjustment.
    pub adjustments: usize,
    /// Scoring calls over a single hierarchy (energy evaluations).
    pub rescorings: usize,
    /// Calls to the model's substructure synthesis.
    pub syntheses: usize,
}

/// A [`CompositionModel`] that times every call and hands it to the model it wraps.
pub struct Timed<'a> {
    inner: &'a dyn CompositionModel,
    times: RefCell<(StepTimes, CallCounts)>,
}

impl<'a> Timed<'a> {
    /// Wraps `inner`, with all times and counts at zero.
    pub fn new(inner: &'a dyn CompositionModel) -> Self {
        Timed {
            inner,
            times: RefCell::new(Default::default()),
        }
    }

    /// Times and counts so far (`other`, `total` and `vq_search` are left to the caller).
    pub fn take(&self) -> (StepTimes, CallCounts) {
        self.times.take()
    }

    fn timed<R>(&self, f: impl FnOnce() -> R, book: impl FnOnce(&mut StepTimes, &mut CallCounts, f64)) -> R {
        let t = Instant::now();
        let r = f();
        let dt = t.elapsed().as_secs_f64();
        let mut g = self.times.borrow_mut();
        let (s, c) = &mut *g;
        book(s, c, dt);
        r
    }
}

impl NodeScorer for Timed<'_> {
    fn node_errors(&self, boxes: &[Obb], hierarchies: &[Hierarchy]) -> Result<Vec<Vec<f64>>> {
        let n = hierarchies.len();
        self.timed(
            || self.inner.node_errors(boxes, hierarchies),
            |s, c, dt| {
                if n > 1 {
                    s.scoring += dt;
                    c.scoring_calls += 1;
                    c.candidates_scored += n;
                } else {
                    s.rescoring += dt;
                    c.rescorings += 1;
                }
            },
        )
    }
}

impl CompositionModel for Timed<'_> {
    fn adjust(&self, boxes: &[Obb], h: &Hierarchy) -> Result<Adjustment> {
        self.timed(
            || self.inner.adjust(boxes, h),
            |s, c, dt| {
                s.adjustment += dt;
                c.adjustments += 1;
            },
        )
    }

    fn synthesize(&self, boxes: &[Obb], h: &Hierarchy, node: NodeId) -> Result<Substructure> {
        self.timed(
            || self.inner.synthesize(boxes, h, node),
            |s, c, dt| {
                s.synthesis += dt;
                c.syntheses += 1;
            },
        )
    }
}

/// One benchmark input.
#[derive(Debug, Clone)]
pub struct SpeedCase {
    /// Label in reports: the input's id, or for a merge the chair's id and its two groups.
    pub name: String,
    /// Which group of cases it belongs to (`compose30`, `merge5-8`).
    pub group: String,
    /// The shape to compose.
    pub input: Shape,
    /// Composition settings (see [`fixed_iterations`]).
    pub options: ComposeOptions,
}

/// Timing of one composition.
#[derive(Debug, Clone, Serialize)]
pub struct CaseTiming {
    /// [`SpeedCase::name`] of the case.
    pub name: String,
    /// [`SpeedCase::group`] of the case.
    pub group: String,
    /// Parts of the input.
    pub parts: usize,
    /// Iterations the composition ran (0 when it failed).
    pub iterations: usize,
    /// Seconds per step.
    pub steps: StepTimes,
    /// Calls per kind.
    pub calls: CallCounts,
    /// Why the composition failed (then the times are not counted).
    pub error: Option<String>,
}

/// Composes every case on this thread and times its steps. A composition that fails is
/// recorded with its error (and no times) rather than ending the run.
pub fn profile(model: &dyn CompositionModel, cases: &[SpeedCase]) -> Vec<CaseTiming> {
    cases
        .iter()
        .map(|case| {
            let timed = Timed::new(model);
            timing::reset();
            let t = Instant::now();
            let result = compose(&timed, &case.input, &case.options);
            let total = t.elapsed().as_secs_f64();
            let (mut steps, calls) = timed.take();
            steps.total = total;
            steps.vq_search = timing::vq_search_seconds();
            steps.other =
                (total - steps.scoring - steps.adjustment - steps.rescoring - steps.synthesis).max(0.0);
            let (iterations, error) = match result {
                Ok(c) => (c.log.len(), None),
                Err(e) => (0, Some(e.to_string())),
            };
            CaseTiming {
                name: case.name.clone(),
                group: case.group.clone(),
                parts: case.input.parts.len(),
                iterations,
                steps,
                calls,
                error,
            }
        })
        .collect()
}

/// Summary of the timings of one group of cases.
#[derive(Debug, Clone, Serialize)]
pub struct GroupSummary {
    /// Name of the group ([`SpeedCase::group`]).
    pub group: String,
    /// Compositions that ran to the end (failed ones are left out of the numbers).
    pub cases: usize,
    /// Compositions that failed with an error.
    pub failed: usize,
    /// Median total time of a composition, in seconds (NaN when none ran to the end).
    pub median_seconds: f64,
    /// Shortest total time, in seconds (NaN when none ran to the end).
    pub min_seconds: f64,
    /// Longest total time, in seconds (NaN when none ran to the end).
    pub max_seconds: f64,
    /// Summed step times of all cases of the group, and their shares.
    pub steps: StepTimes,
    /// `steps` as fractions of their total ([`StepTimes::shares`]).
    pub shares: StepTimes,
}

/// Median, range and step shares per group, in the order groups first appear.
pub fn summarize(timings: &[CaseTiming]) -> Vec<GroupSummary> {
    let mut groups: Vec<String> = Vec::new();
    for t in timings {
        if !groups.contains(&t.group) {
            groups.push(t.group.clone());
        }
    }
    groups
        .into_iter()
        .map(|g| {
            let all = timings.iter().filter(|t| t.group == g);
            let failed = all.clone().filter(|t| t.error.is_some()).count();
            let of: Vec<&CaseTiming> = all.filter(|t| t.error.is_none()).collect();
            let mut secs: Vec<f64> = of.iter().map(|t| t.steps.total).collect();
            secs.sort_by(f64::total_cmp);
            let mut steps = StepTimes::default();
            for t in &of {
                steps.add(&t.steps);
            }
            GroupSummary {
                group: g,
                cases: of.len(),
                failed,
                median_seconds: median(&secs),
                min_seconds: secs.first().copied().unwrap_or(f64::NAN),
                max_seconds: secs.last().copied().unwrap_or(f64::NAN),
                steps,
                shares: steps.shares(),
            }
        })
        .collect()
}

fn median(sorted: &[f64]) -> f64 {
    let n = sorted.len();
    if n == 0 {
        f64::NAN
    } else if n % 2 == 1 {
        sorted[n / 2]
    } else {
        0.5 * (sorted[n / 2 - 1] + sorted[n / 2])
    }
}

/// Options of a speed run: a fixed number of iterations (the early stop is off, as in the
/// timings we compare against) and the paper's M = N = 10.
pub fn fixed_iterations(iterations: usize) -> ComposeOptions {
    ComposeOptions {
        iterations,
        tolerance: f64::NEG_INFINITY,
        ..ComposeOptions::default()
    }
}

/// The test chairs of a GRASS source: a prepared dataset folder (with `index.json`) or the
/// raw GRASS folder (`box_data.mat`, ...), split as `scores import` splits it (seed 0, 20 %).
pub fn grass_test_chairs(dir: &Path) -> Result<Vec<Shape>> {
    if dir.join(crate::io::dataset::INDEX_FILE).is_file() {
        return DatasetIndex::load(dir)?.load_shapes(dir, Some(Split::Test));
    }
    let data = GrassData::read(dir)?;
    let mut out = Vec::new();
    for i in 0..data.shapes {
        if split_for(&data.content_key(i), 0, 0.2) != Split::Test {
            continue;
        }
        // Shapes the importer would skip are skipped here too.
        if let Ok(d) = data.decode(i) {
            if d.shape.parts.len() >= 2 && d.shape.hierarchy.is_some() {
                out.push(d.shape);
            }
        }
    }
    Ok(out)
}

/// A 30-part composition: whole test chairs side by side (the first of them with 10 parts),
/// the last one cut to fill up 30 parts.
pub fn compose30_from_chairs(chairs: &[Shape], iterations: usize) -> Result<SpeedCase> {
    let mut picked: Vec<&Shape> = chairs.iter().filter(|s| s.parts.len() == 10).take(3).collect();
    if picked.len() < 3 {
        let mut by_size: Vec<&Shape> = chairs.iter().collect();
        by_size.sort_by_key(|s| std::cmp::Reverse(s.parts.len()));
        picked = by_size.into_iter().take(5).collect();
    }
    let mut sources = Vec::new();
    let mut left = 30usize;
    for (i, s) in picked.iter().enumerate() {
        if left == 0 {
            break;
        }
        let k = s.parts.len().min(left);
        left -= k;
        sources.push(Source {
            shape: s,
            parts: Some((0..k).collect()),
            offset: Vec3::new(0.9 * i as f64, 0.0, 0.0),
            scale: 1.0,
            rotation: nalgebra::Matrix3::identity(),
        });
    }
    if left > 0 {
        return Err(Error::invalid(
            "speed benchmark",
            "too few chair parts for 30 parts",
        ));
    }
    let shape = assemble(&sources)?.shape;
    Ok(SpeedCase {
        name: shape.id.clone(),
        group: "compose30".into(),
        input: shape,
        options: fixed_iterations(iterations),
    })
}

/// A 30-part composition without data: a synthetic structured layout (hubs with mirrored
/// pairs, rings and rows) with its built hierarchy.
pub fn compose30_synthetic(iterations: usize) -> Result<SpeedCase> {
    let s = synthetic::random_structured(30, 3);
    let parts: Vec<Part> = s.boxes.iter().map(|b| Part::from_obb(*b)).collect();
    // Scale to chair size (GRASS chairs are about 1.5 across).
    let raw = Shape::new("synthetic30", parts, None);
    let src = Source {
        shape: &raw,
        parts: None,
        offset: Vec3::zeros(),
        scale: 1.5 / raw.diagonal().max(1e-12),
        rotation: nalgebra::Matrix3::identity(),
    };
    let shape = assemble(&[src])?.shape;
    Ok(SpeedCase {
        name: "synthetic30".into(),
        group: "compose30".into(),
        input: shape,
        options: fixed_iterations(iterations),
    })
}

/// StructMerge-style merges: for each of the first `count` test chairs with 5 to 8 parts, the
/// first partition of its parts into two groups, the second group moved by 5 % of the diagonal.
pub fn merges_from_chairs(chairs: &[Shape], count: usize, iterations: usize) -> Result<Vec<SpeedCase>> {
    let mut out = Vec::new();
    for s in chairs.iter().filter(|s| (5..=8).contains(&s.parts.len())) {
        if out.len() == count {
            break;
        }
        let Some(case) = partitions(&s.id, s.parts.len(), 0).into_iter().next() else {
            continue;
        };
        let shift = Vec3::new(0.05, 0.03, -0.04) * s.diagonal();
        let sources = [
            Source {
                shape: s,
                parts: Some(case.a.clone()),
                offset: Vec3::zeros(),
                scale: 1.0,
                rotation: nalgebra::Matrix3::identity(),
            },
            Source {
                shape: s,
                parts: Some(case.b.clone()),
                offset: shift,
                scale: 1.0,
                rotation: nalgebra::Matrix3::identity(),
            },
        ];
        let input = assemble(&sources)?.shape;
        out.push(SpeedCase {
            name: format!("{} {:?}|{:?}", s.id, case.a, case.b),
            group: "merge5-8".into(),
            input,
            options: fixed_iterations(iterations),
        });
    }
    Ok(out)
}

/// Merges of synthetic chairs (5 to 8 parts) when no data is at hand.
pub fn merges_synthetic(count: usize, iterations: usize) -> Result<Vec<SpeedCase>> {
    let chairs: Vec<Shape> = (0..count as u64 * 4)
        .filter_map(|seed| {
            let s = synthetic::random_chair(seed);
            let parts: Vec<Part> = s.boxes.iter().map(|b| Part::from_obb(*b)).collect();
            let raw = Shape::new(format!("synthetic-chair-{seed}"), parts, None);
            let src = Source::whole(&raw);
            let shape = assemble(&[src]).ok()?.shape;
            Some(Shape { id: raw.id, ..shape })
        })
        .filter(|s| (5..=8).contains(&s.parts.len()))
        .take(count)
        .collect();
    merges_from_chairs(&chairs, count, iterations)
}

/// The standard cases: the 30-part composition (`iterations30`) and `merges` merges
/// (`iterations_merge`), from GRASS chairs in `data` when given and readable, else synthetic.
/// Returns the cases and where they came from.
pub fn standard_cases(
    data: Option<&Path>,
    merges: usize,
    iterations30: usize,
    iterations_merge: usize,
) -> Result<(Vec<SpeedCase>, String)> {
    if let Some(dir) = data {
        if let Ok(chairs) = grass_test_chairs(dir) {
            let mut cases = vec![compose30_from_chairs(&chairs, iterations30)?];
            cases.extend(merges_from_chairs(&chairs, merges, iterations_merge)?);
            return Ok((cases, format!("GRASS test chairs from {}", dir.display())));
        }
    }
    let mut cases = vec![compose30_synthetic(iterations30)?];
    cases.extend(merges_synthetic(merges, iterations_merge)?);
    Ok((cases, "synthetic shapes (no GRASS data found)".into()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn synthetic_cases_have_the_promised_sizes_and_profiles_add_up() {
        let mut c = compose30_synthetic(3).unwrap();
        // The stand-in cannot synthesise.
        c.options.eta_threshold = 1.0;
        assert_eq!(c.input.parts.len(), 30);
        let m = merges_synthetic(3, 2).unwrap();
        assert_eq!(m.len(), 3);
        assert!(m.iter().all(|c| (5..=8).contains(&c.input.parts.len())));
        let t = profile(&crate::compose::standin::Uniform::FLAT, &[c]);
        let t = &t[0];
        assert_eq!(t.error, None);
        // The early stop is off: every iteration runs, each with one adjustment.
        assert_eq!(t.iterations, 3);
        assert_eq!(t.calls.adjustments, 3);
        assert!(t.calls.scoring_calls >= 3, "{:?}", t.calls);
        let s = t.steps;
        let parts = s.scoring + s.adjustment + s.rescoring + s.synthesis + s.other;
        assert!((parts - s.total).abs() < 1e-6, "{s:?}");
        let g = summarize(&t_all(t));
        assert_eq!((g[0].cases, g[0].failed), (1, 1));
        assert_eq!(g[0].median_seconds, s.total);
        assert!(
            (g[0].shares.scoring + g[0].shares.adjustment + g[0].shares.rescoring + g[0].shares.other - 1.0)
                .abs()
                < 1e-6
        );
    }

    fn t_all(t: &CaseTiming) -> Vec<CaseTiming> {
        let mut failed = t.clone();
        failed.error = Some("broken".into());
        failed.steps.total = 1e6;
        vec![t.clone(), failed]
    }
}
