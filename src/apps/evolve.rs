//! Set evolution by crossover (the paper's first application): a population of shapes grows by
//! children made from two parents, a substructure of one swapped for the substructure of the
//! other that fills the same region, composed by SCORES, and kept only if the prior finds the
//! result about as plausible as the original shapes, it is in one piece, and it is new.

use crate::compose::compose_assembly;
use crate::compose::init::{assemble, Source};
use crate::compose::optimize::{floating_boxes, mean_internal_error, ComposeOptions, CompositionModel};
use crate::error::{Error, Result};
use crate::geom::obb::bounds_of;
use crate::geom::{Obb, Vec3};
use crate::structure::{Node, NodeId, Shape};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// Settings of set evolution: how many crossovers a generation makes and what a child must pass.
#[derive(Debug, Clone)]
pub struct EvolveOptions {
    /// Crossovers per generation (two children each).
    pub offspring: usize,
    /// Seed for picking parents and pieces; each generation mixes in its number.
    pub seed: u64,
    /// Composition settings for each child; its seed is varied per generation and child.
    pub compose: ComposeOptions,
    /// A child is plausible when its mean internal node error is at most this quantile of the
    /// founders' errors (1 = the worst founder's).
    pub plausibility_quantile: f64,
    /// ... and it differs from every member by at least this much ([`shape_distance`]).
    pub novelty: f64,
    /// ... and has at most this many boxes out of contact with the rest.
    pub max_floating: usize,
    /// ... and stands: its centre of mass (uniform solid boxes) over the support polygon of the
    /// boxes on the floor (y up).
    pub must_stand: bool,
}

impl Default for EvolveOptions {
    fn default() -> Self {
        EvolveOptions {
            offspring: 12,
            seed: 0,
            compose: ComposeOptions::default(),
            plausibility_quantile: 0.5,
            novelty: 0.03,
            max_floating: 0,
            must_stand: true,
        }
    }
}

/// One member of the population.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Member {
    /// The shape, with its hierarchy; its id names the member (`g<generation>-<k><a|b>` for
    /// children).
    pub shape: Shape,
    /// 0 for founders.
    pub generation: usize,
    /// Ids of the two parents (empty for founders).
    pub parents: Vec<String>,
    /// Mean internal node error of the shape under the prior (lower is more plausible).
    pub mean_error: f64,
}

/// One crossover attempt and its verdict.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Attempt {
    /// Generation the attempt belongs to (1 for the first).
    pub generation: usize,
    /// Id the child has (or would have had), `g<generation>-<k><a|b>`.
    pub child: String,
    /// Id of the host: the parent that keeps all but its replaced parts.
    pub parent_a: String,
    /// Id of the donor: the parent whose piece is put in.
    pub parent_b: String,
    /// Parts of A replaced, and the parts of B put in their place.
    pub replaced: Vec<usize>,
    /// Part indices of B put in place of `replaced` (empty when no child was made).
    pub inserted: Vec<usize>,
    /// `None` when no child was made.
    pub mean_error: Option<f64>,
    /// Boxes of the child out of contact with the rest (0 when no child was made).
    pub floating: usize,
    /// Least [`shape_distance`] from the child to the members and the children accepted before
    /// it; `None` when no child was made.
    pub distance_to_population: Option<f64>,
    /// Whether the child passed every test and joined the population.
    pub accepted: bool,
    /// Why it was refused (empty when accepted).
    pub reason: String,
}

/// The population and the plausibility bar set by its founders.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Population {
    /// Founders first, then accepted children in the order they were born.
    pub members: Vec<Member>,
    /// Mean internal node error a child must not exceed.
    pub bar: f64,
    /// Generations run so far.
    pub generations: usize,
}

fn mean_error(model: &dyn CompositionModel, shape: &Shape) -> Result<f64> {
    let h = shape
        .hierarchy
        .as_ref()
        .ok_or_else(|| Error::invalid(format!("shape {}", shape.id), "has no hierarchy"))?;
    let e = model
        .node_errors(&shape.boxes(), std::slice::from_ref(h))?
        .remove(0);
    Ok(mean_internal_error(h, &e))
}

impl Population {
    /// Founders: shapes with hierarchies and at least three parts.
    pub fn found(
        model: &dyn CompositionModel,
        shapes: Vec<Shape>,
        opts: &EvolveOptions,
    ) -> Result<Population> {
        if shapes.len() < 2 {
            return Err(Error::invalid("set evolution", "needs at least two founders"));
        }
        if !(0.0..=1.0).contains(&opts.plausibility_quantile) {
            return Err(Error::invalid(
                "set evolution",
                format!(
                    "plausibility quantile {} must be in [0, 1]",
                    opts.plausibility_quantile
                ),
            ));
        }
        let mut members = Vec::with_capacity(shapes.len());
        for s in shapes {
            s.validate()?;
            if s.parts.len() < 3 {
                return Err(Error::invalid(
                    format!("shape {}", s.id),
                    "a founder needs at least three parts",
                ));
            }
            let mean_error = mean_error(model, &s)?;
            members.push(Member {
                shape: s,
                generation: 0,
                parents: vec![],
                mean_error,
            });
        }
        let mut errors: Vec<f64> = members.iter().map(|m| m.mean_error).collect();
        errors.sort_by(f64::total_cmp);
        let at = ((errors.len() - 1) as f64 * opts.plausibility_quantile).round() as usize;
        Ok(Population {
            members,
            bar: errors[at],
            generations: 0,
        })
    }

    /// Runs one generation: `opts.offspring` crossovers of random pairs of the members the
    /// generation starts with, each giving two children (A with B's piece, B with A's);
    /// accepted children join the population (and are parents from the next generation on).
    pub fn evolve(&mut self, model: &dyn CompositionModel, opts: &EvolveOptions) -> Result<Vec<Attempt>> {
        let generation = self.generations + 1;
        let mut rng =
            ChaCha8Rng::seed_from_u64(opts.seed ^ (generation as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15));
        let mut attempts = Vec::with_capacity(2 * opts.offspring);
        let mut born: Vec<Member> = Vec::new();
        // Parents come from the population as the generation starts.
        let n = self.members.len();
        for k in 0..opts.offspring {
            let ia = rng.random_range(0..n);
            let mut ib = rng.random_range(0..n - 1);
            if ib >= ia {
                ib += 1;
            }
            let (a, b) = (&self.members[ia].shape, &self.members[ib].shape);
            let Some(cross) = crossover(a, b, &mut rng) else {
                attempts.push(refused(
                    generation,
                    &format!("g{generation}-{k}a"),
                    a,
                    b,
                    "no substructure to swap",
                ));
                continue;
            };
            // The swap makes two composition tasks (as in the paper): A with B's piece, and B
            // with A's piece.
            let keep_b: Vec<usize> = (0..b.parts.len()).filter(|p| !cross.take_b.contains(p)).collect();
            let tasks = [
                (
                    a,
                    b,
                    &cross.keep_a,
                    &cross.replaced,
                    &cross.take_b,
                    cross.offset_b,
                    "a",
                ),
                (
                    b,
                    a,
                    &keep_b,
                    &cross.take_b,
                    &cross.replaced,
                    -cross.offset_b,
                    "b",
                ),
            ];
            for (t, (host, donor, keep, replaced, take, offset, tag)) in tasks.into_iter().enumerate() {
                let id = format!("g{generation}-{k}{tag}");
                if keep.is_empty() {
                    attempts.push(refused(generation, &id, host, donor, "nothing of the host left"));
                    continue;
                }
                let assembly = assemble(&[
                    Source {
                        parts: Some(keep.clone()),
                        ..Source::whole(host)
                    },
                    Source {
                        parts: Some(take.clone()),
                        offset,
                        ..Source::whole(donor)
                    },
                ])?;
                let options = ComposeOptions {
                    seed: opts
                        .compose
                        .seed
                        .wrapping_add(generation as u64 * 1000 + 2 * k as u64 + t as u64),
                    ..opts.compose.clone()
                };
                let c = compose_assembly(model, &assembly, &options)?;
                let mut child = c.shape;
                child.id = id.clone();
                child.category = host.category.clone();
                let err = mean_error(model, &child)?;
                let floating = floating_boxes(&child);
                let placed: Vec<Obb> = child.placed_boxes().iter().map(|p| p.obb).collect();
                let stands = crate::geom::support::support_with(&placed, 0.03).stands;
                let distance = self
                    .members
                    .iter()
                    .chain(&born)
                    .map(|m| shape_distance(&child, &m.shape))
                    .fold(f64::INFINITY, f64::min);
                let reason = if err > self.bar {
                    format!("implausible (mean node error {err:.3} > {:.3})", self.bar)
                } else if floating > opts.max_floating {
                    format!("{floating} boxes float")
                } else if opts.must_stand && !stands {
                    "does not stand".to_string()
                } else if distance < opts.novelty {
                    format!("not new (distance {distance:.3} to the population)")
                } else {
                    String::new()
                };
                let accepted = reason.is_empty();
                attempts.push(Attempt {
                    generation,
                    child: id,
                    parent_a: host.id.clone(),
                    parent_b: donor.id.clone(),
                    replaced: replaced.clone(),
                    inserted: take.clone(),
                    mean_error: Some(err),
                    floating,
                    distance_to_population: Some(distance),
                    accepted,
                    reason,
                });
                if accepted {
                    born.push(Member {
                        shape: child,
                        generation,
                        parents: vec![host.id.clone(), donor.id.clone()],
                        mean_error: err,
                    });
                }
            }
        }
        self.members.extend(born);
        self.generations = generation;
        Ok(attempts)
    }
}

fn refused(generation: usize, id: &str, a: &Shape, b: &Shape, reason: &str) -> Attempt {
    Attempt {
        generation,
        child: id.to_string(),
        parent_a: a.id.clone(),
        parent_b: b.id.clone(),
        replaced: vec![],
        inserted: vec![],
        mean_error: None,
        floating: 0,
        distance_to_population: None,
        accepted: false,
        reason: reason.to_string(),
    }
}

/// A crossover: the parts of A kept, the parts of B taken, and where B's parts go (an offset
/// after both are centred, as [`assemble`] centres sources).
#[derive(Debug, Clone, PartialEq)]
pub struct Crossover {
    /// Part indices of A kept in the child.
    pub keep_a: Vec<usize>,
    /// Part indices of A's swapped substructure (all of A's parts not in `keep_a`).
    pub replaced: Vec<usize>,
    /// Part indices of B's substructure put in their place.
    pub take_b: Vec<usize>,
    /// Offset of B's parts, in shape units, that puts the centre of their bounds on the centre
    /// of the replaced piece's bounds.
    pub offset_b: Vec3,
}

/// Bounds of the placed boxes of the parts under `node`, relative to the shape's bounds centre.
fn node_bounds(shape: &Shape, node: NodeId) -> Option<(Vec3, Vec3)> {
    let h = shape.hierarchy.as_ref()?;
    let parts = h.all_parts(node);
    let boxes: Vec<Obb> = shape
        .placed_boxes()
        .into_iter()
        .filter(|b| parts.contains(&b.part))
        .map(|b| b.obb)
        .collect();
    let (lo, hi) = bounds_of(&boxes)?;
    let (slo, shi) = shape.bounds();
    let c = (slo + shi) * 0.5;
    Some((lo - c, hi - c))
}

fn iou(a: &(Vec3, Vec3), b: &(Vec3, Vec3)) -> f64 {
    let inter: f64 = (0..3)
        .map(|i| (a.1[i].min(b.1[i]) - a.0[i].max(b.0[i])).max(0.0))
        .product();
    let vol = |x: &(Vec3, Vec3)| (0..3).map(|i| (x.1[i] - x.0[i]).max(1e-9)).product::<f64>();
    inter / (vol(a) + vol(b) - inter).max(1e-12)
}

/// Least overlap (intersection over union of the bounds) of the two pieces a crossover swaps:
/// below it B has nothing that plays the part of A's piece.
pub const MIN_PIECE_OVERLAP: f64 = 0.3;

/// Picks a substructure of A (a node other than the root, not inside a group with explicit
/// copies) and the substructure of B whose bounds, both shapes centred, overlap it most; the
/// child is A without the first plus B's second, moved so the two substructures' bounds share
/// their centre. `None` when either shape has no hierarchy or nothing fits.
pub fn crossover(a: &Shape, b: &Shape, rng: &mut impl Rng) -> Option<Crossover> {
    let (ha, hb) = (a.hierarchy.as_ref()?, b.hierarchy.as_ref()?);
    let candidates = |s: &Shape| -> Vec<NodeId> {
        let h = s.hierarchy.as_ref().expect("checked");
        let parents = h.parents();
        let n = s.parts.len();
        h.post_order()
            .into_iter()
            .filter(|&id| id != h.root && !h.under_explicit_copies(&parents, id))
            // A symmetry generator goes with its group.
            .filter(|&id| !matches!(parents[id].map(|p| &h.nodes[p]), Some(Node::Sym { .. })))
            .filter(|&id| {
                let k = h.all_parts(id).len();
                k >= 1 && k < n
            })
            .collect()
    };
    let in_a = candidates(a);
    let in_b = candidates(b);
    if in_a.is_empty() || in_b.is_empty() {
        return None;
    }
    let na = in_a[rng.random_range(0..in_a.len())];
    let ba = node_bounds(a, na)?;
    let nb = in_b
        .iter()
        .copied()
        .filter_map(|id| node_bounds(b, id).map(|bb| (id, iou(&ba, &bb), bb)))
        .max_by(|x, y| x.1.total_cmp(&y.1))?;
    if nb.1 <= MIN_PIECE_OVERLAP {
        return None;
    }
    let replaced = ha.all_parts(na);
    let keep_a: Vec<usize> = (0..a.parts.len()).filter(|p| !replaced.contains(p)).collect();
    let take_b = hb.all_parts(nb.0);
    if keep_a.is_empty() || take_b.is_empty() {
        return None;
    }
    // `assemble` centres each source on the centre of its whole bounds (as `node_bounds` is
    // relative to): B's piece moves so its centre lands on the centre of A's replaced piece.
    let offset_b = (ba.0 + ba.1) * 0.5 - (nb.2 .0 + nb.2 .1) * 0.5;
    Some(Crossover {
        keep_a,
        replaced,
        take_b,
        offset_b,
    })
}

/// How different two shapes are: the mean, over the boxes of each (symmetry instances
/// included), of the corner distance to the nearest box of the other, relative to the larger
/// diagonal. 0 for the same boxes.
pub fn shape_distance(a: &Shape, b: &Shape) -> f64 {
    let pa: Vec<Obb> = a.placed_boxes().iter().map(|p| p.obb).collect();
    let pb: Vec<Obb> = b.placed_boxes().iter().map(|p| p.obb).collect();
    if pa.is_empty() || pb.is_empty() {
        return f64::INFINITY;
    }
    let one_way = |x: &[Obb], y: &[Obb]| {
        x.iter()
            .map(|p| {
                y.iter()
                    .map(|q| p.corner_distance(q))
                    .fold(f64::INFINITY, f64::min)
            })
            .sum::<f64>()
            / x.len() as f64
    };
    let diag = a.diagonal().max(b.diagonal()).max(1e-12);
    0.5 * (one_way(&pa, &pb) + one_way(&pb, &pa)) / diag
}

/// A picture of accepted children: one row each, parent A (red), parent B (green) and the child
/// coloured by where its parts came from (synthesised parts blue).
pub fn gallery(population: &Population, attempts: &[&Attempt]) -> Result<crate::render::RgbImage> {
    use crate::render::{grid, part_colors, render_items, ColorBy, RenderItem, RenderOptions, View};
    if attempts.is_empty() {
        return Err(Error::invalid("gallery", "no children to draw"));
    }
    let find = |id: &str| {
        population
            .members
            .iter()
            .find(|m| m.shape.id == id)
            .map(|m| &m.shape)
            .ok_or_else(|| Error::invalid("gallery", format!("no member {id}")))
    };
    let opts = RenderOptions::gallery(vec![View::ThreeQuarter]);
    let mut tiles = Vec::with_capacity(3 * attempts.len());
    for at in attempts {
        let (a, b, c) = (find(&at.parent_a)?, find(&at.parent_b)?, find(&at.child)?);
        let by = ColorBy::Provenance {
            sources: vec![a.id.clone(), b.id.clone()],
        };
        // Parents in one colour each, whatever their own ancestry.
        let plain = |s: &Shape| {
            let mut s = s.clone();
            for p in &mut s.parts {
                p.provenance = None;
            }
            s
        };
        let (pa, pb) = (plain(a), plain(b));
        for (shape, caption) in [
            (&pa, format!("A {}", a.id)),
            (&pb, format!("B {}", b.id)),
            (
                c,
                format!("{} err {:.2}", c.id, at.mean_error.unwrap_or(f64::NAN)),
            ),
        ] {
            let mut item = RenderItem::new(shape, None);
            item.colors = Some(part_colors(shape, &by));
            item.caption = Some(caption);
            tiles.push(render_items(&[item], &opts)?);
        }
    }
    Ok(grid(&tiles, 3).expect("at least one child"))
}

/// The attempts as CSV.
pub fn attempts_csv(attempts: &[Attempt]) -> String {
    let mut s = String::from(
        "generation,child,parent_a,parent_b,replaced,inserted,mean_error,floating,distance_to_population,accepted,reason\n",
    );
    let list = |v: &[usize]| v.iter().map(|x| x.to_string()).collect::<Vec<_>>().join(" ");
    let num = |x: Option<f64>| x.map_or(String::new(), |v| format!("{v:.5}"));
    for a in attempts {
        s.push_str(&format!(
            "{},{},{},{},{},{},{},{},{},{},\"{}\"\n",
            a.generation,
            a.child,
            a.parent_a,
            a.parent_b,
            list(&a.replaced),
            list(&a.inserted),
            num(a.mean_error),
            a.floating,
            num(a.distance_to_population),
            a.accepted,
            a.reason.replace('"', "'")
        ));
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::compose::standin::Uniform;
    use crate::structure::builder::{build_hierarchy, BuildOptions};
    use crate::structure::synthetic::{chair, random_chair};
    use crate::structure::Part;

    /// Every substructure is plausible and nothing moves: composition keeps the assembled boxes.
    const STILL: Uniform = Uniform::STILL;

    fn shape(id: &str, boxes: &[Obb]) -> Shape {
        let h = build_hierarchy(boxes, &BuildOptions::default());
        Shape::new(id, boxes.iter().map(|b| Part::from_obb(*b)).collect(), Some(h))
    }

    fn founders(n: usize) -> Vec<Shape> {
        (0..n)
            .map(|i| shape(&format!("f{i}"), &random_chair(i as u64).boxes))
            .collect()
    }

    #[test]
    fn crossover_puts_b_s_piece_where_a_s_was() {
        let a = shape("a", &chair(true).boxes);
        // B: the same chair twice as wide, moved away.
        let wide: Vec<Obb> = chair(false)
            .boxes
            .iter()
            .map(|b| Obb {
                center: Vec3::new(b.center.x * 2.0 + 5.0, b.center.y, b.center.z - 3.0),
                lengths: Vec3::new(b.lengths.x * 2.0, b.lengths.y, b.lengths.z),
                ..*b
            })
            .collect();
        let b = shape("b", &wide);
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let mut made = 0;
        for _ in 0..20 {
            let Some(c) = crossover(&a, &b, &mut rng) else {
                continue;
            };
            made += 1;
            // A's parts are split between kept and replaced.
            let mut all: Vec<usize> = c.keep_a.iter().chain(&c.replaced).copied().collect();
            all.sort();
            assert_eq!(all, (0..a.parts.len()).collect::<Vec<_>>());
            let child = assemble(&[
                Source {
                    parts: Some(c.keep_a.clone()),
                    ..Source::whole(&a)
                },
                Source {
                    parts: Some(c.take_b.clone()),
                    offset: c.offset_b,
                    ..Source::whole(&b)
                },
            ])
            .unwrap()
            .shape;
            // B's piece is centred where A's replaced piece was (A centred on its bounds).
            let a_centred = assemble(&[Source::whole(&a)]).unwrap().shape;
            let centre = |s: &Shape, pick: &dyn Fn(&crate::structure::PlacedBox) -> bool| {
                let boxes: Vec<Obb> = s
                    .placed_boxes()
                    .into_iter()
                    .filter(|p| pick(p))
                    .map(|p| p.obb)
                    .collect();
                let (lo, hi) = bounds_of(&boxes).unwrap();
                (lo + hi) * 0.5
            };
            let from_b = |p: &crate::structure::PlacedBox| {
                child.parts[p.part].provenance.as_ref().unwrap().shape == "b"
            };
            let was = |p: &crate::structure::PlacedBox| c.replaced.contains(&p.part);
            assert!((centre(&child, &from_b) - centre(&a_centred, &was)).norm() < 1e-9);
        }
        assert!(made >= 10, "{made} crossovers of 20");
    }

    #[test]
    fn shape_distance_is_zero_for_the_same_boxes_and_grows_with_change() {
        let a = shape("a", &chair(true).boxes);
        assert!(shape_distance(&a, &a) < 1e-12);
        let mut moved = a.clone();
        moved.parts[0].obb.center.y += 0.2;
        let d = shape_distance(&a, &moved);
        assert!(d > 0.0 && (d - shape_distance(&moved, &a)).abs() < 1e-12);
        moved.parts[1].obb.center.y += 0.2;
        assert!(shape_distance(&a, &moved) > d);
    }

    #[test]
    fn bad_founders_are_refused() {
        let opts = EvolveOptions::default();
        assert!(Population::found(&STILL, founders(1), &opts).is_err());
        let tiny = shape("tiny", &chair(false).boxes[..2]);
        let err = Population::found(&STILL, vec![founders(1).remove(0), tiny], &opts).unwrap_err();
        assert!(err.to_string().contains("three parts"), "{err}");
        let bad_q = EvolveOptions {
            plausibility_quantile: 1.5,
            ..Default::default()
        };
        assert!(Population::found(&STILL, founders(3), &bad_q).is_err());
    }

    #[test]
    fn generations_are_seeded_and_children_mix_two_parents() {
        let opts = EvolveOptions {
            offspring: 10,
            novelty: 0.01,
            max_floating: 100,
            must_stand: false,
            compose: ComposeOptions {
                iterations: 2,
                eta_threshold: 1.0,
                ..Default::default()
            },
            ..Default::default()
        };
        let run = || {
            let mut p = Population::found(&STILL, founders(5), &opts).unwrap();
            let a = p.evolve(&STILL, &opts).unwrap();
            (p, a)
        };
        let (p1, a1) = run();
        let (_, a2) = run();
        assert!(a1.len() >= 10 && a1.len() <= 20);
        assert_eq!(
            a1.iter()
                .map(|a| (a.child.clone(), a.parent_a.clone(), a.accepted))
                .collect::<Vec<_>>(),
            a2.iter()
                .map(|a| (a.child.clone(), a.parent_a.clone(), a.accepted))
                .collect::<Vec<_>>()
        );
        let kept: Vec<&Attempt> = a1.iter().filter(|a| a.accepted).collect();
        assert!(!kept.is_empty());
        assert_eq!(p1.members.len(), 5 + kept.len());
        for at in &kept {
            // First-generation parents are founders; the child holds parts of both.
            assert!(at.parent_a.starts_with('f') && at.parent_b.starts_with('f'));
            let child = &p1.members.iter().find(|m| m.shape.id == at.child).unwrap().shape;
            let from: std::collections::BTreeSet<&str> = child
                .parts
                .iter()
                .filter_map(|p| p.provenance.as_ref().map(|v| v.shape.as_str()))
                .collect();
            assert_eq!(from.len(), 2, "{from:?}");
            assert!(at.distance_to_population.unwrap() >= opts.novelty);
        }
        // A second generation continues the numbering and may breed children.
        let mut p = p1;
        let a3 = p.evolve(&STILL, &opts).unwrap();
        assert!(a3.iter().all(|a| a.generation == 2 && a.child.starts_with("g2-")));
        // Both children of a swap are tried: the second has the roles of its parents swapped.
        let pairs: Vec<(&Attempt, &Attempt)> = a1
            .windows(2)
            .filter(|w| w[0].child.ends_with('a') && w[1].child.ends_with('b'))
            .map(|w| (&w[0], &w[1]))
            .collect();
        assert!(!pairs.is_empty());
        for (x, y) in pairs {
            assert_eq!((&x.parent_a, &x.parent_b), (&y.parent_b, &y.parent_a));
            assert_eq!((&x.replaced, &x.inserted), (&y.inserted, &y.replaced));
        }
        assert_eq!(p.generations, 2);
    }
}
