//! Hierarchy inference: importance-sampled regrouping of the current hierarchy that lowers the
//! total VQ error (paper, "Alternating step 1").
//!
//! Going top-down, node n (never the root) is picked with p_n = exp(-E_n^2 / (sigma^2 E_max^2)):
//! a picked node is a plausible substructure and is transplanted verbatim, and none of its
//! descendants is picked. Everything above the picked nodes is regrouped at random into up to
//! M new hierarchies; the best candidate over N rounds replaces the hierarchy if it lowers the
//! total error.

use crate::error::Result;
use crate::geom::Obb;
use crate::structure::{Hierarchy, Node, NodeId};
use rand::Rng;

/// Scores candidate hierarchies over the same boxes: the VQ error of every node of every
/// hierarchy (0 for leaves). Implementations batch all candidates through the network at once.
pub trait NodeScorer {
    /// For each of `hierarchies` over `boxes`, the error of every node, indexed by node id.
    fn node_errors(&self, boxes: &[Obb], hierarchies: &[Hierarchy]) -> Result<Vec<Vec<f64>>>;
}

/// Total energy of a hierarchy: the sum of its node errors.
pub fn energy(errors: &[f64]) -> f64 {
    errors.iter().sum()
}

/// Settings of hierarchy inference ([`infer_hierarchy`]).
#[derive(Debug, Clone)]
pub struct ResampleOptions {
    /// Width of the selection probability (paper: 0.6).
    pub sigma: f64,
    /// Candidate regroupings per round (paper: M = 10).
    pub candidates: usize,
    /// Rounds (paper: N = 10).
    pub rounds: usize,
    /// How strongly random regrouping prefers merging nearby units (0 = uniformly random pairs).
    /// Distances are in units of the shape's bounding diagonal.
    pub locality: f64,
}

impl Default for ResampleOptions {
    fn default() -> Self {
        ResampleOptions {
            sigma: 0.6,
            candidates: 10,
            rounds: 10,
            locality: 8.0,
        }
    }
}

/// What hierarchy inference did.
#[derive(Debug, Clone)]
pub struct ResampleOutcome {
    /// The best hierarchy found (the input one when no candidate lowered the energy).
    pub hierarchy: Hierarchy,
    /// Node errors of `hierarchy`, indexed by node id.
    pub errors: Vec<f64>,
    /// Energy (summed node errors) of the input hierarchy.
    pub energy_before: f64,
    /// Energy of `hierarchy` (at most `energy_before`).
    pub energy_after: f64,
    /// Hierarchies scored, the input one included.
    pub candidates_scored: usize,
}

/// Picks the nodes to keep verbatim and returns the units to regroup: picked subtrees, symmetry
/// groups (never split, their instances depend on them) and leaves not under a picked node.
pub fn select_units(h: &Hierarchy, errors: &[f64], sigma: f64, rng: &mut impl Rng) -> Vec<NodeId> {
    let max = h
        .post_order()
        .into_iter()
        .filter(|&id| !matches!(h.nodes[id], Node::Leaf { .. }))
        .map(|id| errors[id])
        .fold(0.0f64, f64::max);
    let mut units = Vec::new();
    let mut stack = vec![(h.root, true)];
    while let Some((id, is_root)) = stack.pop() {
        match &h.nodes[id] {
            Node::Leaf { .. } => units.push(id),
            Node::Sym { .. } if !is_root => units.push(id),
            node => {
                let p = if is_root {
                    0.0
                } else if max <= 0.0 {
                    1.0
                } else {
                    (-(errors[id] * errors[id]) / (sigma * sigma * max * max)).exp()
                };
                if !is_root && rng.random::<f64>() < p {
                    units.push(id);
                } else {
                    let kids: Vec<NodeId> = node.children().collect();
                    if kids.len() == 1 {
                        // A root symmetry node: keep it, regroup below it.
                        units.push(id);
                    } else {
                        for c in kids.into_iter().rev() {
                            stack.push((c, false));
                        }
                    }
                }
            }
        }
    }
    units
}

/// A random binary grouping of `units` (subtrees of `h`): repeatedly merges a random pair,
/// nearby pairs (by box-centre distance relative to `scale`) being more likely.
///
/// The pair weights exp(-locality d) are computed once per pair (a merged group only adds
/// its own), and each draw walks the pairs in the same order with the same sums as a full
/// recomputation would, so the result for a given random stream does not depend on that.
pub fn random_regroup(
    h: &Hierarchy,
    units: &[NodeId],
    boxes: &[Obb],
    scale: f64,
    locality: f64,
    rng: &mut impl Rng,
) -> Hierarchy {
    let mut out = Hierarchy {
        root: 0,
        nodes: vec![],
    };
    // (node id in `out`, centre, weight) of the current groups.
    let mut groups: Vec<(NodeId, nalgebra::Vector3<f64>, f64)> = units
        .iter()
        .map(|&u| {
            let parts = h.leaf_parts(u);
            let centre = parts
                .iter()
                .map(|&p| boxes[p].center)
                .sum::<nalgebra::Vector3<f64>>()
                / parts.len() as f64;
            (h.graft_into(u, &mut out, &|p| p), centre, parts.len() as f64)
        })
        .collect();
    let weight = |a: &nalgebra::Vector3<f64>, b: &nalgebra::Vector3<f64>| {
        let d = (a - b).norm() / scale.max(1e-12);
        (-locality * d).exp()
    };
    // Pair weights by slot; `slots[i]` is the slot of `groups[i]`. Every group ever made gets
    // a slot: units first, then one per merge.
    let cap = (2 * groups.len()).max(1);
    let mut w = vec![0.0f64; cap * cap];
    let mut slots: Vec<usize> = (0..groups.len()).collect();
    for i in 0..groups.len() {
        for j in i + 1..groups.len() {
            w[i * cap + j] = weight(&groups[i].1, &groups[j].1);
        }
    }
    let mut next_slot = groups.len();
    while groups.len() > 1 {
        let n = groups.len();
        let pair = |i: usize, j: usize| w[slots[i] * cap + slots[j]];
        let mut total = 0.0;
        for i in 0..n {
            for j in i + 1..n {
                total += pair(i, j);
            }
        }
        let mut pick = rng.random::<f64>() * total;
        let mut chosen = (n - 2, n - 1);
        'draw: for i in 0..n {
            for j in i + 1..n {
                pick -= pair(i, j);
                if pick <= 0.0 {
                    chosen = (i, j);
                    break 'draw;
                }
            }
        }
        let (i, j) = chosen;
        let (a, b) = if rng.random::<bool>() { (i, j) } else { (j, i) };
        let (ga, gb) = (groups[a], groups[b]);
        let id = out.push(Node::Adj {
            left: ga.0,
            right: gb.0,
        });
        let wt = ga.2 + gb.2;
        let merged = (id, (ga.1 * ga.2 + gb.1 * gb.2) / wt, wt);
        groups.remove(i.max(j));
        groups.remove(i.min(j));
        slots.remove(i.max(j));
        slots.remove(i.min(j));
        // The merged group comes last: its pairs are (k, merged) for every remaining k.
        let s = next_slot;
        next_slot += 1;
        for (k, g) in groups.iter().enumerate() {
            w[slots[k] * cap + s] = weight(&g.1, &merged.1);
        }
        groups.push(merged);
        slots.push(s);
    }
    out.root = groups[0].0;
    out.compacted()
}

/// One hierarchy-inference step: N rounds of M candidates, each round scored in one batch.
pub fn infer_hierarchy(
    scorer: &dyn NodeScorer,
    boxes: &[Obb],
    current: &Hierarchy,
    opts: &ResampleOptions,
    rng: &mut impl Rng,
) -> Result<ResampleOutcome> {
    let scale = crate::geom::obb::bounds_of(boxes)
        .map(|(lo, hi)| (hi - lo).norm())
        .unwrap_or(1.0);
    let mut best = current.clone();
    let mut best_errors = scorer
        .node_errors(boxes, std::slice::from_ref(current))?
        .remove(0);
    let energy_before = energy(&best_errors);
    let mut best_energy = energy_before;
    let mut scored = 1;
    for _ in 0..opts.rounds {
        let mut candidates = Vec::with_capacity(opts.candidates);
        for _ in 0..opts.candidates {
            let units = select_units(&best, &best_errors, opts.sigma, rng);
            if units.len() < 3 {
                // Two units have one grouping only: nothing to resample.
                continue;
            }
            let c = random_regroup(&best, &units, boxes, scale, opts.locality, rng);
            if c != best && !candidates.contains(&c) {
                candidates.push(c);
            }
        }
        if candidates.is_empty() {
            continue;
        }
        let errors = scorer.node_errors(boxes, &candidates)?;
        scored += candidates.len();
        for (c, e) in candidates.into_iter().zip(errors) {
            let en = energy(&e);
            if en < best_energy {
                best_energy = en;
                best = c;
                best_errors = e;
            }
        }
    }
    Ok(ResampleOutcome {
        hierarchy: best,
        errors: best_errors,
        energy_before,
        energy_after: best_energy,
        candidates_scored: scored,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geom::Vec3;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    /// Error of an internal node = volume of the bounding box of its leaves: prefers
    /// hierarchies that group nearby boxes first.
    struct CompactnessScorer;

    impl NodeScorer for CompactnessScorer {
        fn node_errors(&self, boxes: &[Obb], hs: &[Hierarchy]) -> Result<Vec<Vec<f64>>> {
            Ok(hs
                .iter()
                .map(|h| {
                    (0..h.nodes.len())
                        .map(|id| match h.nodes[id] {
                            Node::Leaf { .. } => 0.0,
                            _ => {
                                let parts = h.leaf_parts(id);
                                let (lo, hi) =
                                    crate::geom::obb::bounds_of(parts.iter().map(|&p| &boxes[p])).unwrap();
                                let d = hi - lo;
                                d.x * d.y * d.z
                            }
                        })
                        .collect()
                })
                .collect())
        }
    }

    fn row(n: usize) -> Vec<Obb> {
        (0..n)
            .map(|i| Obb::axis_aligned(Vec3::new(i as f64, 0.0, 0.0), Vec3::new(0.9, 0.9, 0.9)))
            .collect()
    }

    /// A deliberately bad hierarchy: alternate boxes paired first.
    fn scrambled(n: usize) -> Hierarchy {
        let order: Vec<usize> = (0..n).step_by(2).chain((1..n).step_by(2)).collect();
        let mut h = Hierarchy::leaf(order[0]);
        for &p in &order[1..] {
            let l = h.push(Node::Leaf { part: p });
            h.root = h.push(Node::Adj {
                left: h.root,
                right: l,
            });
        }
        h
    }

    #[test]
    fn inference_lowers_energy_and_keeps_parts() {
        let boxes = row(8);
        let h0 = scrambled(8);
        h0.validate(8).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let mut h = h0.clone();
        let mut last = f64::INFINITY;
        for _ in 0..5 {
            let out = infer_hierarchy(
                &CompactnessScorer,
                &boxes,
                &h,
                &ResampleOptions::default(),
                &mut rng,
            )
            .unwrap();
            out.hierarchy.validate(8).unwrap();
            assert!(out.energy_after <= out.energy_before);
            assert!(out.energy_after <= last);
            last = out.energy_after;
            h = out.hierarchy;
        }
        let e0 = energy(&CompactnessScorer.node_errors(&boxes, &[h0]).unwrap()[0]);
        assert!(last < 0.8 * e0, "{last} vs {e0}");
    }

    /// The straightforward form: every pair weight recomputed for every draw.
    fn regroup_reference(
        h: &Hierarchy,
        units: &[NodeId],
        boxes: &[Obb],
        scale: f64,
        locality: f64,
        rng: &mut impl Rng,
    ) -> Hierarchy {
        let mut out = Hierarchy {
            root: 0,
            nodes: vec![],
        };
        let mut groups: Vec<(NodeId, Vec3, f64)> = units
            .iter()
            .map(|&u| {
                let parts = h.leaf_parts(u);
                let c = parts.iter().map(|&p| boxes[p].center).sum::<Vec3>() / parts.len() as f64;
                (h.graft_into(u, &mut out, &|p| p), c, parts.len() as f64)
            })
            .collect();
        while groups.len() > 1 {
            let n = groups.len();
            let mut pairs = Vec::new();
            let mut total = 0.0;
            for i in 0..n {
                for j in i + 1..n {
                    let d = (groups[i].1 - groups[j].1).norm() / scale.max(1e-12);
                    let w = (-locality * d).exp();
                    total += w;
                    pairs.push((i, j, w));
                }
            }
            let mut pick = rng.random::<f64>() * total;
            let mut chosen = pairs[pairs.len() - 1];
            for &pair in &pairs {
                pick -= pair.2;
                if pick <= 0.0 {
                    chosen = pair;
                    break;
                }
            }
            let (i, j, _) = chosen;
            let (a, b) = if rng.random::<bool>() { (i, j) } else { (j, i) };
            let (ga, gb) = (groups[a], groups[b]);
            let id = out.push(Node::Adj {
                left: ga.0,
                right: gb.0,
            });
            let w = ga.2 + gb.2;
            let merged = (id, (ga.1 * ga.2 + gb.1 * gb.2) / w, w);
            groups.remove(i.max(j));
            groups.remove(i.min(j));
            groups.push(merged);
        }
        out.root = groups[0].0;
        out.compacted()
    }

    #[test]
    fn cached_pair_weights_draw_exactly_as_recomputed_ones() {
        // Boxes in a jittered 3D grid, so distances are all different.
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        let boxes: Vec<Obb> = (0..30)
            .map(|i| {
                let c = Vec3::new((i % 4) as f64, (i / 4 % 3) as f64, (i / 12) as f64)
                    + Vec3::new(rng.random(), rng.random(), rng.random()) * 0.3;
                Obb::axis_aligned(c, Vec3::new(0.2, 0.2, 0.2))
            })
            .collect();
        let h = scrambled(30);
        let errors = vec![1.0; h.nodes.len()];
        for seed in 0..40 {
            let mut r1 = ChaCha8Rng::seed_from_u64(seed);
            let units = select_units(&h, &errors, 0.6, &mut r1);
            let mut r2 = r1.clone();
            let locality = [0.0, 2.0, 8.0, 40.0][seed as usize % 4];
            let a = random_regroup(&h, &units, &boxes, 5.0, locality, &mut r1);
            let b = regroup_reference(&h, &units, &boxes, 5.0, locality, &mut r2);
            assert_eq!(a, b, "seed {seed}");
            assert_eq!(r1.random::<u64>(), r2.random::<u64>(), "same draws used");
        }
    }

    #[test]
    fn root_is_never_a_unit_and_symmetry_is_never_split() {
        let boxes = row(4);
        let mut h = Hierarchy::leaf(0);
        let l1 = h.push(Node::Leaf { part: 1 });
        let s = h.push(Node::Sym {
            child: l1,
            symmetry: crate::geom::Symmetry::Reflect {
                normal: Vec3::x(),
                point: Vec3::new(1.5, 0.0, 0.0),
            },
            copies: vec![2],
        });
        let a = h.push(Node::Adj { left: 0, right: s });
        let l3 = h.push(Node::Leaf { part: 3 });
        h.root = h.push(Node::Adj { left: a, right: l3 });
        h.validate(4).unwrap();
        let errors = vec![0.0; h.nodes.len()];
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        for _ in 0..20 {
            let units = select_units(&h, &errors, 0.6, &mut rng);
            assert!(!units.contains(&h.root));
            let c = random_regroup(&h, &units, &boxes, 4.0, 8.0, &mut rng);
            c.validate(4).unwrap();
            assert_eq!(c.type_counts().2, 1);
        }
    }

    /// The form composition asks for: many regroupings of one set of boxes, sharing subtrees.
    #[test]
    fn fast_pass_matches_tensors_on_candidate_hierarchies_with_the_chair_model() {
        use crate::model::{same_as_tensors, Model, TreeRef};
        use crate::structure::builder::{build_hierarchy, BuildOptions};
        use crate::structure::synthetic;
        use rand::SeedableRng;
        use rand_chacha::ChaCha8Rng;
        let model = Model::load(concat!(env!("CARGO_MANIFEST_DIR"), "/models/chair")).unwrap();
        let s = synthetic::random_structured(24, 4);
        let scale = 1.5
            / crate::geom::obb::bounds_of(&s.boxes)
                .map(|(l, h)| (h - l).norm())
                .unwrap();
        let boxes: Vec<Obb> = s
            .boxes
            .iter()
            .map(|b| Obb {
                center: b.center * scale,
                lengths: b.lengths * scale,
                axes: b.axes,
            })
            .collect();
        let h0 = build_hierarchy(&boxes, &BuildOptions::default());
        assert!(h0.type_counts().2 > 0, "the layout has symmetry groups");
        let errors = model
            .vq_errors(&boxes, std::slice::from_ref(&h0))
            .unwrap()
            .remove(0);
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let mut hs: Vec<Hierarchy> = vec![h0.clone()];
        for _ in 0..12 {
            let units = select_units(&h0, &errors, 0.6, &mut rng);
            hs.push(random_regroup(&h0, &units, &boxes, 1.5, 8.0, &mut rng));
        }
        let forest: Vec<TreeRef> = hs
            .iter()
            .map(|h| TreeRef {
                boxes: &boxes,
                hierarchy: h,
            })
            .collect();
        same_as_tensors(&model, &forest);
    }
}
