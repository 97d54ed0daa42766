//! Does the composition energy see contact? Real shapes are compared with themselves with their
//! lower parts (cut at the seat, as [`super::cross`] cuts them) lowered by a share of the
//! diagonal: the lowered shape should score worse. Each configuration's hierarchy is inferred
//! ([`infer_hierarchy`], seeded) and each is scored under the best of the hierarchies found for
//! any of them (moved with the lower parts), as composition compares an adjustment under one
//! hierarchy; with the full energy ([`EnergyWeights`]) and with the prior alone.
//!
//! [`fit_detachment_weight`] fits the detachment weight on training shapes from the same kind
//! of corruption (lower parts lowered, or the upper parts slid sideways, by 2 to 15% of the
//! diagonal): the smallest weight that makes the energy rise for a given share of them.

use super::cross::{split_parts, CutRule};
use super::scorecard::{Scorecard, ScorecardOptions};
use crate::compose::energy::{combine, detachment, EnergyWeights};
use crate::compose::resample::{energy, infer_hierarchy, NodeScorer, ResampleOptions};
use crate::error::Result;
use crate::geom::Vec3;
use crate::structure::Shape;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::Serialize;

/// Settings of the check.
#[derive(Debug, Clone)]
pub struct EnergyCheckOptions {
    /// How far the lower parts are lowered, shares of the diagonal.
    pub drops: Vec<f64>,
    /// Where shapes are cut into upper and lower parts.
    pub cut: CutRule,
    /// Weights of the detachment and support terms in the full energy.
    pub weights: EnergyWeights,
    /// Settings of the hierarchy inference each configuration is scored under.
    pub resample: ResampleOptions,
    /// Seed of the hierarchy inference (the same for every configuration).
    pub seed: u64,
}

impl Default for EnergyCheckOptions {
    fn default() -> Self {
        EnergyCheckOptions {
            drops: vec![0.05, 0.10],
            cut: CutRule::Seat,
            weights: EnergyWeights::default(),
            resample: ResampleOptions::default(),
            seed: 0,
        }
    }
}

/// One configuration's energy: the prior's part (VQ error summed over the inferred hierarchy)
/// and the whole.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct Energy {
    /// The prior's VQ error summed over the nodes of the inferred hierarchy.
    pub prior: f64,
    /// The full energy: `prior` plus the weighted detachment and support terms.
    pub total: f64,
    /// Detachment of the configuration ([`detachment`], at the weights' tolerance): 0 when
    /// every piece touches another.
    pub detachment: f64,
    /// Summed pairwise overlap volume of the boxes over their total volume (the scorecard's
    /// interpenetration).
    pub interpenetration: f64,
    /// Pairs of boxes that touch (within the weights' tolerance): what the contact term counts.
    pub contacts: usize,
}

/// One shape: its energy as it is and with its lower parts lowered by each drop.
#[derive(Debug, Clone, Serialize)]
pub struct ShapeEnergies {
    /// Id of the shape.
    pub shape: String,
    /// Energy of the shape as it is.
    pub original: Energy,
    /// Energy with the lower parts lowered, one per drop, in the order of the drops.
    pub lowered: Vec<Energy>,
}

/// Per drop: the share of shapes that score worse lowered, with the full energy and with the
/// prior alone, and the mean change of each relative to the original's prior energy (the full
/// energy can be near zero or negative: the contact term takes energy off).
#[derive(Debug, Clone, Serialize)]
pub struct DropSummary {
    /// How far the lower parts were lowered, share of the diagonal.
    pub drop: f64,
    /// Shapes checked.
    pub shapes: usize,
    /// Share of shapes (0..=1) whose full energy is higher lowered.
    pub worse_total: f64,
    /// Share of shapes (0..=1) whose prior energy is higher lowered.
    pub worse_prior: f64,
    /// Mean change of the full energy lowered, relative to the original's prior energy.
    pub mean_change_total: f64,
    /// Mean change of the prior energy lowered, relative to the original's prior energy.
    pub mean_change_prior: f64,
    /// Share of shapes whose lowered copy still has every piece touching another and
    /// interpenetrates less than the original: its lower parts ran up through the upper ones
    /// (legs through the seat), and lowered they still hold it, deeper in or less far through.
    pub attached_less_overlap: f64,
    /// Share of the other shapes (lowered copy detached, or overlapping as much or more) whose
    /// full energy is higher lowered.
    pub worse_total_of_the_rest: f64,
}

/// The shape with the parts `lower` moved down by `dy` (symmetry groups within them with them).
pub fn lowered(shape: &Shape, lower: &[usize], dy: f64) -> Shape {
    let mut s = shape.clone();
    let shift = Vec3::new(0.0, -dy, 0.0);
    for &p in lower {
        s.parts[p].obb.center += shift;
    }
    if let Some(h) = s.hierarchy.as_mut() {
        h.translate_groups(&|p| lower.contains(&p), &shift);
    }
    s
}

/// The energy of a shape under the hierarchy inferred for it from its own (seeded).
pub fn energy_of(model: &dyn NodeScorer, shape: &Shape, opts: &EnergyCheckOptions) -> Result<Energy> {
    let inferred = with_inferred_hierarchy(model, shape, opts)?;
    energy_under(model, &inferred, opts)
}

/// The shape with the hierarchy the seeded inference finds for it (starting from its own).
fn with_inferred_hierarchy(
    model: &dyn NodeScorer,
    shape: &Shape,
    opts: &EnergyCheckOptions,
) -> Result<Shape> {
    let h = shape
        .hierarchy
        .as_ref()
        .ok_or_else(|| crate::Error::invalid(format!("shape {}", shape.id), "has no hierarchy"))?;
    let mut rng = ChaCha8Rng::seed_from_u64(opts.seed);
    let out = infer_hierarchy(model, &shape.boxes(), h, &opts.resample, &mut rng)?;
    let mut inferred = shape.clone();
    inferred.hierarchy = Some(out.hierarchy);
    Ok(inferred)
}

/// Pairs of the shape's placed boxes that touch, as the contact term counts them.
fn contacts(shape: &Shape, tolerance: f64) -> usize {
    let boxes: Vec<crate::geom::Obb> = shape.placed_boxes().iter().map(|b| b.obb).collect();
    crate::compose::energy::touching_pairs_of(&boxes, tolerance)
}

/// The energy of a shape under its own hierarchy.
fn energy_under(model: &dyn NodeScorer, shape: &Shape, opts: &EnergyCheckOptions) -> Result<Energy> {
    let one = std::slice::from_ref(
        shape
            .hierarchy
            .as_ref()
            .expect("composition shapes have hierarchies"),
    );
    let prior = energy(&model.node_errors(&shape.boxes(), one)?[0]);
    Ok(Energy {
        prior,
        total: combine(prior, shape, &opts.weights),
        detachment: detachment(shape, opts.weights.tolerance),
        interpenetration: Scorecard::of(shape, &ScorecardOptions::default())?.interpenetration,
        contacts: contacts(shape, opts.weights.tolerance),
    })
}

/// Energies of the shape and of its lowered copies (`drops` in shape units, 0 first), each the
/// lowest under any of the hierarchies inferred for one of them (moved with its lower parts).
/// The energy is a minimum over hierarchies and each inference a random search: a hierarchy
/// found for the lowered shape is as good a candidate for the original, so each comparison is
/// made over the same pool, as composition compares an adjustment under the current hierarchy.
fn pooled_energies(
    model: &dyn NodeScorer,
    shape: &Shape,
    lower: &[usize],
    drops: &[f64],
    opts: &EnergyCheckOptions,
) -> Result<Vec<Energy>> {
    let configs: Vec<Shape> = drops.iter().map(|&d| lowered(shape, lower, d)).collect();
    let found = configs
        .iter()
        .map(|c| with_inferred_hierarchy(model, c, opts).map(|s| s.hierarchy.expect("set")))
        .collect::<Result<Vec<_>>>()?;
    let shift = |dy: f64| Vec3::new(0.0, -dy, 0.0);
    configs
        .iter()
        .zip(drops)
        .map(|(c, &d)| {
            let mut best: Option<Energy> = None;
            for (h, &from) in found.iter().zip(drops) {
                let mut h = h.clone();
                h.translate_groups(&|p| lower.contains(&p), &shift(d - from));
                let mut under = c.clone();
                under.hierarchy = Some(h);
                let e = energy_under(model, &under, opts)?;
                if best.is_none_or(|b| e.total < b.total) {
                    best = Some(e);
                }
            }
            Ok(best.expect("at least one configuration"))
        })
        .collect()
}

/// Energies of every shape with lower parts (others are skipped), in parallel.
pub fn check(
    model: &(dyn NodeScorer + Sync),
    shapes: &[Shape],
    opts: &EnergyCheckOptions,
) -> Result<Vec<ShapeEnergies>> {
    shapes
        .par_iter()
        .filter_map(|s| {
            let (upper, lower) = split_parts(s, opts.cut);
            (!upper.is_empty() && !lower.is_empty()).then_some((s, lower))
        })
        .map(|(s, lower)| {
            let diag = s.diagonal();
            let drops: Vec<f64> = std::iter::once(0.0)
                .chain(opts.drops.iter().map(|d| d * diag))
                .collect();
            let mut energies = pooled_energies(model, s, &lower, &drops, opts)?;
            let original = energies.remove(0);
            Ok(ShapeEnergies {
                shape: s.id.clone(),
                original,
                lowered: energies,
            })
        })
        .collect()
}

/// Whether the shape's `k`th lowered copy is still attached and overlaps less than the original.
fn still_holds(r: &ShapeEnergies, k: usize) -> bool {
    let l = &r.lowered[k];
    l.detachment == 0.0 && l.interpenetration < r.original.interpenetration - 1e-9
}

/// Per-drop shares of shapes scoring worse and mean relative changes.
pub fn summarize(results: &[ShapeEnergies], drops: &[f64]) -> Vec<DropSummary> {
    let n = results.len().max(1) as f64;
    drops
        .iter()
        .enumerate()
        .map(|(k, &drop)| {
            let share =
                |f: &dyn Fn(&ShapeEnergies) -> bool| results.iter().filter(|r| f(r)).count() as f64 / n;
            let change = |f: &dyn Fn(&Energy) -> f64| {
                results
                    .iter()
                    .map(|r| (f(&r.lowered[k]) - f(&r.original)) / r.original.prior.abs().max(1e-12))
                    .sum::<f64>()
                    / n
            };
            DropSummary {
                drop,
                shapes: results.len(),
                worse_total: share(&|r| r.lowered[k].total > r.original.total),
                worse_prior: share(&|r| r.lowered[k].prior > r.original.prior),
                mean_change_total: change(&|e| e.total),
                mean_change_prior: change(&|e| e.prior),
                attached_less_overlap: share(&|r| still_holds(r, k)),
                worse_total_of_the_rest: {
                    let rest: Vec<&ShapeEnergies> = results.iter().filter(|r| !still_holds(r, k)).collect();
                    rest.iter()
                        .filter(|r| r.lowered[k].total > r.original.total)
                        .count() as f64
                        / rest.len().max(1) as f64
                },
            }
        })
        .collect()
}

/// What the fit found.
#[derive(Debug, Clone, Serialize)]
pub struct WeightFit {
    /// Corruptions that detached something (the others say nothing about the weight).
    pub corruptions: usize,
    /// Of those, the share the prior alone already scores worse.
    pub prior_worse: f64,
    /// The smallest weight scoring `coverage` of them worse.
    pub weight: f64,
    /// The coverage asked for, clamped to 0..=1.
    pub coverage: f64,
}

/// The detachment weight that makes `coverage` of detaching corruptions of `shapes` score worse
/// than the shape itself: for each corruption (lower parts lowered, or upper parts slid along x
/// or z, by 2 to 15% of the diagonal) the weight `w` with `prior change + w * detachment
/// change = 0`; the `coverage` quantile of those (0 when the prior alone is enough). Each
/// configuration is scored under the shape's own hierarchy (what the prior was trained on).
pub fn fit_detachment_weight(
    model: &(dyn NodeScorer + Sync),
    shapes: &[Shape],
    coverage: f64,
    tolerance: f64,
    seed: u64,
) -> Result<WeightFit> {
    let needed: Vec<Option<(f64, bool)>> = shapes
        .par_iter()
        .enumerate()
        .map(|(i, s)| -> Result<Option<(f64, bool)>> {
            let (upper, lower) = split_parts(s, CutRule::Seat);
            let Some(h) = &s.hierarchy else { return Ok(None) };
            if upper.is_empty() || lower.is_empty() {
                return Ok(None);
            }
            let mut rng = ChaCha8Rng::seed_from_u64(seed ^ (i as u64).wrapping_mul(0x9e37_79b9));
            let diag = s.diagonal();
            let amount = rng.random_range(0.02..=0.15) * diag;
            let corrupted = match rng.random_range(0..3) {
                0 => lowered(s, &lower, amount),
                k => {
                    let mut c = s.clone();
                    let shift = if k == 1 {
                        Vec3::new(amount, 0.0, 0.0)
                    } else {
                        Vec3::new(0.0, 0.0, amount)
                    };
                    for &p in &upper {
                        c.parts[p].obb.center += shift;
                    }
                    if let Some(h) = c.hierarchy.as_mut() {
                        h.translate_groups(&|p| upper.contains(&p), &shift);
                    }
                    c
                }
            };
            let prior = |x: &Shape| -> Result<f64> {
                Ok(energy(
                    &model.node_errors(&x.boxes(), std::slice::from_ref(h))?[0],
                ))
            };
            let d_det = detachment(&corrupted, tolerance) - detachment(s, tolerance);
            if d_det <= 1e-9 {
                return Ok(None);
            }
            let d_prior = prior(&corrupted)? - prior(s)?;
            Ok(Some(((-d_prior / d_det).max(0.0), d_prior > 0.0)))
        })
        .collect::<Result<_>>()?;
    let mut ws: Vec<f64> = needed.iter().flatten().map(|&(w, _)| w).collect();
    let prior_worse = needed.iter().flatten().filter(|(_, worse)| *worse).count();
    if ws.is_empty() {
        return Err(crate::Error::invalid(
            "weight fit",
            "no corruption detached anything",
        ));
    }
    ws.sort_by(f64::total_cmp);
    let q = coverage.clamp(0.0, 1.0);
    Ok(WeightFit {
        corruptions: ws.len(),
        prior_worse: prior_worse as f64 / ws.len() as f64,
        weight: ws[((ws.len() - 1) as f64 * q).round() as usize],
        coverage: q,
    })
}

/// What the contact weight fit found.
#[derive(Debug, Clone, Serialize)]
pub struct ContactFit {
    /// Shapes with lower parts to lower.
    pub shapes: usize,
    /// Of those, the share scoring worse lowered without the contact term.
    pub worse_without: f64,
    /// The smallest weight scoring `coverage` of them worse.
    pub weight: f64,
    /// The coverage asked for, clamped to 0..=1.
    pub coverage: f64,
}

/// The contact weight that makes `coverage` of `shapes` score worse with their lower parts
/// lowered by `drop` (a share of the diagonal) than as they are, as [`check`] scores them with
/// `opts` (whose contact weight is ignored): per shape, the weight at which the contacts the
/// lowered copy lost make up for what the rest of the energy gained (0 where it already scores
/// worse, none where it lost no contact); the `coverage` quantile of those.
pub fn fit_contact_weight(
    model: &(dyn NodeScorer + Sync),
    shapes: &[Shape],
    drop: f64,
    coverage: f64,
    opts: &EnergyCheckOptions,
) -> Result<ContactFit> {
    let mut without = opts.clone();
    without.weights.contact = 0.0;
    without.drops = vec![drop];
    let results = check(model, shapes, &without)?;
    if results.is_empty() {
        return Err(crate::Error::invalid(
            "contact weight fit",
            "no shape has parts below its seat to lower",
        ));
    }
    let mut needed: Vec<f64> = results
        .iter()
        .map(|r| {
            let (o, l) = (&r.original, &r.lowered[0]);
            let gained = l.total - o.total;
            let lost = o.contacts as f64 - l.contacts as f64;
            if gained > 0.0 {
                0.0
            } else if lost > 0.0 {
                // Just past the tie: the lowered copy must score strictly worse.
                (-gained / lost) * (1.0 + 1e-6) + 1e-9
            } else {
                f64::INFINITY
            }
        })
        .collect();
    needed.sort_by(f64::total_cmp);
    let q = coverage.clamp(0.0, 1.0);
    let weight = needed[((needed.len() - 1) as f64 * q).round() as usize];
    if !weight.is_finite() {
        return Err(crate::Error::invalid(
            "contact weight fit",
            format!(
                "no weight scores {:.0}% of the lowered shapes worse (too few lose a contact)",
                100.0 * q
            ),
        ));
    }
    Ok(ContactFit {
        shapes: results.len(),
        worse_without: needed.iter().filter(|&&w| w == 0.0).count() as f64 / needed.len() as f64,
        weight,
        coverage: q,
    })
}

/// Bars: the share of shapes scoring worse lowered, per drop, full energy and prior alone.
pub fn chart(summary: &[DropSummary]) -> Result<crate::render::RgbImage> {
    use crate::plot::{BarChart, BarSeries};
    let mut c = BarChart::new(format!(
        "Lowered lower parts score worse ({} shapes)",
        summary.first().map_or(0, |s| s.shapes)
    ));
    c.x_label = "lowered by (share of the diagonal)".into();
    c.y_label = "share of shapes scoring worse".into();
    c.categories = summary.iter().map(|s| format!("{:.2}", s.drop)).collect();
    c.series = vec![
        BarSeries::new(
            "prior alone (paper)",
            summary.iter().map(|s| s.worse_prior).collect(),
        ),
        BarSeries::new(
            "prior + detachment + support + contact",
            summary.iter().map(|s| s.worse_total).collect(),
        ),
    ];
    c.render()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geom::Obb;
    use crate::structure::{Hierarchy, Node, NodeId, Part};

    /// Every node errs 1: only the physical terms tell configurations apart.
    const FLAT: crate::compose::standin::Uniform = crate::compose::standin::Uniform::FLAT;

    fn stool() -> Shape {
        let b = |c: [f64; 3], l: [f64; 3]| Part::from_obb(Obb::axis_aligned(c.into(), l.into()));
        let mut parts = vec![b([0.0, 0.5, 0.0], [0.6, 0.05, 0.6])];
        for (x, z) in [(-0.25, -0.25), (0.25, -0.25), (-0.25, 0.25), (0.25, 0.25)] {
            parts.push(b([x, 0.2375, z], [0.05, 0.475, 0.05]));
        }
        Shape::new("stool", parts, Some(Hierarchy::chain(5)))
    }

    /// [`stool`] with a seat 0.1 thick and legs running up through it to its top.
    fn through_stool() -> Shape {
        let mut through = stool();
        through.parts[0].obb.lengths.y = 0.1;
        for p in &mut through.parts[1..] {
            p.obb.center.y = 0.275;
            p.obb.lengths.y = 0.55;
        }
        through
    }

    /// [`through_stool`] whose front legs run on up to an arm that also rests on a back.
    fn armed_stool() -> Shape {
        let b = |c: [f64; 3], l: [f64; 3]| Part::from_obb(Obb::axis_aligned(c.into(), l.into()));
        let mut armed = through_stool();
        for p in &mut armed.parts[3..5] {
            p.obb.center.y = 0.4;
            p.obb.lengths.y = 0.8;
        }
        armed.parts.push(b([-0.25, 0.825, 0.0], [0.05, 0.05, 0.55]));
        armed.parts.push(b([0.0, 0.725, -0.275], [0.6, 0.35, 0.05]));
        armed.hierarchy = Some(Hierarchy::chain(7));
        armed
    }

    #[test]
    fn lowered_legs_score_worse_with_the_physical_terms_only() {
        let shapes = vec![stool()];
        let opts = EnergyCheckOptions::default();
        let r = check(&FLAT, &shapes, &opts).unwrap();
        assert_eq!(r.len(), 1);
        let s = summarize(&r, &opts.drops);
        assert_eq!(s.len(), 2);
        for d in &s {
            assert_eq!(d.worse_total, 1.0, "{d:?}");
            assert_eq!(d.worse_prior, 0.0, "{d:?}");
            // Legs ending under the seat detach lowered: not a run-through shape.
            assert_eq!(d.attached_less_overlap, 0.0, "{d:?}");
            assert_eq!(d.worse_total_of_the_rest, 1.0, "{d:?}");
        }
        assert!(r[0].lowered.iter().all(|e| e.detachment > 0.0), "{r:?}");
        assert_eq!(r[0].original.detachment, 0.0);
        // A stool with a seat 0.1 thick and legs running up through it to its top: lowered by
        // 0.05 or 0.1 of the diagonal they still hold it (within the contact tolerance), with
        // less of them inside it.
        let r = check(&FLAT, &[through_stool()], &opts).unwrap();
        assert!(r[0].lowered.iter().all(|e| e.detachment == 0.0), "{r:?}");
        let s = summarize(&r, &opts.drops);
        for d in &s {
            assert_eq!(d.attached_less_overlap, 1.0, "{d:?}");
            assert_eq!(d.worse_total, 0.0, "{d:?}");
        }
        // Lowered, the arm of [`armed_stool`] still hangs on the back (nothing detaches) but no
        // longer rests on the leg, and only the contact term sees that.
        let armed = armed_stool();
        // (Lowered by 0.1, the rear legs come out of the seat.)
        let opts = EnergyCheckOptions {
            drops: vec![0.05],
            ..opts
        };
        let r = check(&FLAT, std::slice::from_ref(&armed), &opts).unwrap();
        assert!(r[0].lowered.iter().all(|e| e.detachment == 0.0), "{r:?}");
        assert!(
            r[0].lowered.iter().all(|e| e.contacts < r[0].original.contacts),
            "{r:?}"
        );
        assert!(summarize(&r, &opts.drops).iter().all(|d| d.worse_total == 1.0));
        let mut without = opts.clone();
        without.weights.contact = 0.0;
        let r = check(&FLAT, &[armed], &without).unwrap();
        assert!(summarize(&r, &opts.drops).iter().all(|d| d.worse_total == 0.0));
        // The legs moved down, nothing else.
        let low = lowered(&shapes[0], &[1, 2, 3, 4], 0.1);
        assert!((low.parts[1].obb.center.y - 0.1375).abs() < 1e-12);
        assert_eq!(low.parts[0], shapes[0].parts[0]);
    }

    /// Node error depends on the grouping only (the parts under each node), not on the boxes.
    struct Grouping;
    impl NodeScorer for Grouping {
        fn node_errors(&self, _: &[Obb], hs: &[Hierarchy]) -> Result<Vec<Vec<f64>>> {
            Ok(hs
                .iter()
                .map(|h| {
                    (0..h.nodes.len())
                        .map(|id: NodeId| {
                            let p = h.leaf_parts(id);
                            let odd = p.iter().filter(|&&i| i % 2 == 1).count() as f64;
                            if p.len() < 2 {
                                0.0
                            } else {
                                odd * odd + p.iter().sum::<usize>() as f64 * 0.1
                            }
                        })
                        .collect()
                })
                .collect())
        }
    }

    #[test]
    fn configurations_compared_share_the_hierarchies_found_for_any_of_them() {
        let shapes = vec![stool()];
        let opts = EnergyCheckOptions {
            seed: 5,
            ..Default::default()
        };
        let r = &check(&Grouping, &shapes, &opts).unwrap()[0];
        // The prior sees the grouping only: pooled, every configuration gets the same best one.
        for low in &r.lowered {
            assert_eq!(low.prior, r.original.prior, "{r:?}");
        }
        // ... no worse than what each configuration's own search found.
        let diag = shapes[0].diagonal();
        assert!(r.original.prior <= energy_of(&Grouping, &shapes[0], &opts).unwrap().prior);
        for (low, d) in r.lowered.iter().zip(&opts.drops) {
            let own = energy_of(&Grouping, &lowered(&shapes[0], &[1, 2, 3, 4], d * diag), &opts).unwrap();
            assert!(
                low.prior <= own.prior && low.total <= own.total,
                "{low:?} vs {own:?}"
            );
            assert!(low.total > r.original.total, "lowered legs still detach: {r:?}");
        }
    }

    /// Node error = the mean height of the node's boxes: lower is "better", so the prior
    /// prefers legs hanging low and only a large enough detachment weight says otherwise.
    struct Heights;
    impl NodeScorer for Heights {
        fn node_errors(&self, b: &[Obb], hs: &[Hierarchy]) -> Result<Vec<Vec<f64>>> {
            Ok(hs
                .iter()
                .map(|h| {
                    (0..h.nodes.len())
                        .map(|id: NodeId| {
                            if matches!(h.nodes[id], Node::Leaf { .. }) {
                                return 0.0;
                            }
                            let p = h.leaf_parts(id);
                            1.0 + p.iter().map(|&i| b[i].center.y).sum::<f64>() / p.len() as f64
                        })
                        .collect()
                })
                .collect())
        }
    }

    #[test]
    fn the_fitted_contact_weight_is_where_the_lost_pairs_outweigh_the_prior() {
        // A prior that prefers low parts scores the lowered armed stool better; the fitted
        // weight is where the pairs it lost make up for that, and no further.
        let opts = EnergyCheckOptions {
            drops: vec![0.05],
            ..Default::default()
        };
        let fit = fit_contact_weight(&Heights, &[armed_stool()], 0.05, 1.0, &opts).unwrap();
        assert_eq!((fit.shapes, fit.worse_without), (1, 0.0), "{fit:?}");
        assert!(fit.weight > 0.0, "{fit:?}");
        let worse = |w: f64| {
            let mut o = opts.clone();
            o.weights.contact = w;
            summarize(&check(&Heights, &[armed_stool()], &o).unwrap(), &o.drops)[0].worse_total
        };
        assert_eq!(worse(fit.weight), 1.0);
        assert_eq!(worse(fit.weight * 0.99), 0.0);
        // The stool whose legs only run through the seat loses no pair lowered: no weight will do.
        assert!(fit_contact_weight(&Heights, &[through_stool()], 0.05, 1.0, &opts).is_err());
    }

    #[test]
    fn the_fitted_weight_makes_detached_shapes_score_worse() {
        let shapes: Vec<Shape> = (0..40).map(|_| stool()).collect();
        // A prior blind to contact needs no weight beyond zero to be ordered...
        let flat = fit_detachment_weight(&FLAT, &shapes, 0.99, 0.01, 3).unwrap();
        assert!(flat.corruptions > 0);
        assert_eq!((flat.prior_worse, flat.weight), (0.0, 0.0));
        // ... one that prefers low legs needs a positive one, and with it they score worse.
        let fit = fit_detachment_weight(&Heights, &shapes, 0.99, 0.01, 3).unwrap();
        assert!(fit.weight > 0.0 && fit.prior_worse < 0.5, "{fit:?}");
        // Scored under the shape's own hierarchy, as the fit scores them.
        let opts = EnergyCheckOptions {
            weights: EnergyWeights {
                detachment: fit.weight * 1.01,
                ..EnergyWeights::default()
            },
            resample: ResampleOptions {
                rounds: 0,
                ..ResampleOptions::default()
            },
            ..Default::default()
        };
        let s = summarize(&check(&Heights, &shapes[..1], &opts).unwrap(), &opts.drops);
        assert!(
            s.iter().all(|d| d.worse_total == 1.0 && d.worse_prior == 0.0),
            "{s:?}"
        );
    }
}
