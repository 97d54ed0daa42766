//! Structural edits proposed from the shape's own evidence, as re-synthesis candidates beside
//! the generative decoder: a part whose mirror image across one of the shape's reflection planes
//! is missing gets that image added, and a part that nearly coincides with another is proposed
//! for removal. The prior decides (see `optimize::compose`): an edit is kept under the same rule
//! as a decoded substructure. The generative decoder re-lays out a whole substructure from one
//! code, which rarely keeps the other parts where they were; these edits change one part and
//! leave the rest alone.

use crate::error::{Error, Result};
use crate::geom::contact::overlap_volume;
use crate::geom::{Obb, Symmetry, Vec3};
use crate::structure::induced_hierarchy;
use crate::structure::{Hierarchy, Node, NodeId, Part, Shape};

/// One proposed edit.
#[derive(Debug, Clone, PartialEq)]
pub enum EditKind {
    /// Remove this part (it nearly coincides with another box).
    Remove {
        /// Index of the part in `Shape::parts`.
        part: usize,
    },
    /// Add instance 1 of `symmetry` (a reflection, or one step of a rotation) applied to
    /// placed box `source` (an index into [`Shape::placed_boxes`]): the missing member of a
    /// symmetric arrangement.
    Complete {
        /// Index into [`Shape::placed_boxes`] of the box to reflect or turn.
        source: usize,
        /// The reflection or rotation whose instance 1 is the new box.
        symmetry: Symmetry,
    },
    /// Give each of `nodes` (the groups of legs resting on the ground on one side) its image
    /// across `plane` as new parts: the legs a shape that tips over lacks (a seat on one
    /// source's front legs whose rear legs went up into its back). A group that is a
    /// reflection keeps it, the new legs beside the old inside it (as the datasets group four
    /// legs); other legs get their partners as adjacent leaves.
    Support {
        /// The hierarchy nodes whose legs are mirrored.
        nodes: Vec<NodeId>,
        /// The plane mirroring them.
        plane: Symmetry,
    },
}

/// A proposed structural edit and how strongly the shape asks for it.
#[derive(Debug, Clone, PartialEq)]
pub struct Edit {
    /// What the edit changes.
    pub kind: EditKind,
    /// How strongly the shape asks for the edit, in [0, 1]: for a completion, the share of the
    /// boxes (all of them for a reflection, those at the orbit's height for a rotation) that
    /// the symmetry maps onto boxes once the part is added (1 = the part was the only hole);
    /// for a removal, one minus its [`dissimilarity`] to its twin. Composition tries an edit
    /// when this exceeds its threshold (eta_T).
    pub evidence: f64,
}

/// How far apart two boxes are, relative to the larger one's diagonal (0 = the same box).
pub fn dissimilarity(a: &Obb, b: &Obb) -> f64 {
    a.corner_distance(b) / a.diagonal().max(b.diagonal()).max(1e-12)
}

/// Share of `b`'s volume inside `a` or of `a`'s inside `b`, whichever is larger.
fn overlap_ratio(a: &Obb, b: &Obb) -> f64 {
    // Bounding spheres apart: no overlap, without clipping polyhedra.
    if (a.center - b.center).norm() > 0.5 * (a.diagonal() + b.diagonal()) {
        return 0.0;
    }
    overlap_volume(a, b) / a.volume().min(b.volume()).max(1e-12)
}

/// Twins: boxes this close ([`dissimilarity`]) are the same part placed twice.
pub const TWIN_DISSIMILARITY: f64 = 0.3;

/// A part this close to another box ([`dissimilarity`]) is proposed for removal: the same part
/// placed twice, not two neighbouring parts alike in shape (those differ by 0.15 and more;
/// duplicates after noise and adjustment by 0.04 to 0.08).
pub const DUPLICATE_DISSIMILARITY: f64 = 0.15;

/// A completed part must be at least this far (centre to centre, relative to the shape
/// diagonal) from every part like it.
pub const SLOT_SPACING: f64 = 0.12;

/// A box centred this close (relative to the shape diagonal) to a new box's centre takes its
/// slot, whatever its size: under box noise a part's mirror lands near, not on, its partner.
pub const SLOT_NEAR: f64 = 0.08;

/// Plane offsets scored per candidate normal (the most voted ones).
const MAX_PLANE_OFFSETS: usize = 6;

/// A mirror image that overlaps an existing box by more than this share is not a missing part.
pub const MIRROR_MAX_OVERLAP: f64 = 0.3;

/// Whether `image` stands where box `o` is: within `reach` (corner distance) and a twin of it
/// ([`dissimilarity`] under [`TWIN_DISSIMILARITY`]; thin parts close together are not twins).
fn lands_on(image: &Obb, o: &Obb, reach: f64) -> bool {
    let limit = reach.min(TWIN_DISSIMILARITY * image.diagonal().max(o.diagonal()));
    // Corners within `limit` of each other put the bounding boxes' faces within `limit` too:
    // an exact, cheap rejection before the corner distance.
    let ((alo, ahi), (blo, bhi)) = (image.aabb(), o.aabb());
    if (alo - blo).amax() >= limit || (ahi - bhi).amax() >= limit {
        return false;
    }
    image.corner_distance(o) < limit
}

/// Boxes sorted by the low x of their bounds, to find the few a box may land on ([`lands_on`]
/// rejects boxes whose bounds differ by `reach` or more) without trying them all.
struct Landing<'a> {
    boxes: &'a [Obb],
    /// (low x of the bounds, box index), ascending.
    by_x: Vec<(f64, usize)>,
}

impl<'a> Landing<'a> {
    fn new(boxes: &'a [Obb]) -> Self {
        let mut by_x: Vec<(f64, usize)> = boxes.iter().enumerate().map(|(i, b)| (b.aabb().0.x, i)).collect();
        by_x.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        Landing { boxes, by_x }
    }

    /// Whether `image` lands on any of the boxes (as `boxes.iter().any(lands_on)`).
    fn any(&self, image: &Obb, reach: f64) -> bool {
        let x = image.aabb().0.x;
        let start = self.by_x.partition_point(|&(bx, _)| bx <= x - reach);
        self.by_x[start..]
            .iter()
            .take_while(|&&(bx, _)| bx < x + reach)
            .any(|&(_, i)| lands_on(image, &self.boxes[i], reach))
    }
}

/// Share of `boxes` (0..=1) whose image across `plane` lands on a box: within `reach` (corner
/// distance) of it and a twin of it ([`dissimilarity`] under [`TWIN_DISSIMILARITY`]).
pub fn coverage(boxes: &[Obb], plane: &Symmetry, reach: f64) -> f64 {
    let landing = Landing::new(boxes);
    let matched = boxes
        .iter()
        .filter(|b| landing.any(&plane.apply(b, 1), reach))
        .count();
    matched as f64 / boxes.len().max(1) as f64
}

/// Boxes of about the same size (side lengths sorted, each within 30% plus 2% of `diag`):
/// candidates for being copies of one part.
fn alike(a: &Obb, b: &Obb, diag: f64) -> bool {
    alike_sorted(&sorted_lengths(a), &sorted_lengths(b), diag)
}

fn sorted_lengths(b: &Obb) -> [f64; 3] {
    let mut l = [b.lengths.x, b.lengths.y, b.lengths.z];
    l.sort_by(f64::total_cmp);
    l
}

/// [`alike`] on side lengths already sorted.
fn alike_sorted(x: &[f64; 3], y: &[f64; 3], diag: f64) -> bool {
    (0..3).all(|i| (x[i] - y[i]).abs() <= 0.3 * x[i].max(y[i]) + 0.02 * diag)
}

/// The reflection planes a shape offers: for each candidate normal (those of the hierarchy's
/// reflection groups, and x and z, y being up), the offset that maps most boxes onto boxes
/// within `reach`, tried at the midpoints of pairs of boxes of about the same size and at the
/// centres of single boxes. Fitting the offset rather than taking the centre of the bounds
/// keeps the plane right when a part is missing on one side or a group has drifted.
pub fn reflection_planes(shape: &Shape, reach: f64) -> Vec<Symmetry> {
    let boxes: Vec<Obb> = shape.placed_boxes().iter().map(|b| b.obb).collect();
    let diag = shape.diagonal().max(1e-12);
    let mut normals: Vec<Vec3> = vec![Vec3::x(), Vec3::z()];
    if let Some(h) = &shape.hierarchy {
        for id in h.post_order() {
            if let Node::Sym {
                symmetry: Symmetry::Reflect { normal, .. },
                ..
            } = h.nodes[id]
            {
                if !normals.iter().any(|m| m.dot(&normal).abs() > 0.99) {
                    normals.push(normal);
                }
            }
        }
    }
    let sizes: Vec<[f64; 3]> = boxes.iter().map(sorted_lengths).collect();
    let mut out = Vec::new();
    for n in normals {
        // Each box on the plane, and each pair of alike boxes mirrored by it, votes for an
        // offset; only the most voted offsets are scored (scoring is quadratic in the boxes).
        let mut votes: Vec<f64> = Vec::new();
        for (i, a) in boxes.iter().enumerate() {
            votes.push(n.dot(&a.center));
            for (j, b) in boxes.iter().enumerate().skip(i + 1) {
                if alike_sorted(&sizes[i], &sizes[j], diag) {
                    votes.push(n.dot(&(a.center + b.center)) * 0.5);
                }
            }
        }
        votes.sort_by(f64::total_cmp);
        let width = 0.01 * diag;
        let mut clusters: Vec<(usize, f64)> = Vec::new();
        let mut start = 0;
        while start < votes.len() {
            let mut end = start;
            while end + 1 < votes.len() && votes[end + 1] - votes[start] < width {
                end += 1;
            }
            let members = &votes[start..=end];
            clusters.push((members.len(), members.iter().sum::<f64>() / members.len() as f64));
            start = end + 1;
        }
        clusters.sort_by_key(|c| std::cmp::Reverse(c.0));
        clusters.truncate(MAX_PLANE_OFFSETS);
        let offsets: Vec<f64> = clusters.into_iter().map(|c| c.1).collect();
        let mut best: Option<(f64, Symmetry)> = None;
        for d in offsets {
            let plane = Symmetry::Reflect {
                normal: n,
                point: n * d,
            };
            let c = coverage(&boxes, &plane, reach);
            if best.as_ref().is_none_or(|b| c > b.0) {
                best = Some((c, plane));
            }
        }
        out.extend(best.map(|b| b.1));
    }
    out
}

/// Parts whose leaf can be removed or wrapped: not under a group with explicit copies (its
/// copies must keep matching the generator) and not the generator of a group with implied
/// instances (that would change the whole group).
fn editable(h: &Hierarchy, parents: &[Option<NodeId>], leaf: NodeId) -> bool {
    !h.under_explicit_copies(parents, leaf)
        && !matches!(parents[leaf].map(|p| &h.nodes[p]), Some(Node::Sym { .. }))
}

/// The outermost group above `id` it belongs to: climbs while the parent is a symmetry group or
/// lies under explicit copies.
fn outermost_group(h: &Hierarchy, parents: &[Option<NodeId>], mut id: NodeId) -> NodeId {
    while let Some(p) = parents[id] {
        if !(matches!(h.nodes[p], Node::Sym { .. }) || h.under_explicit_copies(parents, p)) {
            break;
        }
        id = p;
    }
    id
}

fn leaf_of(h: &Hierarchy, part: usize) -> Option<NodeId> {
    let parents = h.parents();
    (0..h.nodes.len()).find(|&id| {
        matches!(h.nodes[id], Node::Leaf { part: p } if p == part) && (id == h.root || parents[id].is_some())
    })
}

/// Edits the shape's geometry asks for: [`propose_removals`] then [`propose_completions`].
/// `reach` (an absolute distance, compared with [`Obb::corner_distance`]) is how close a mirror
/// image must come to a box to count as that box.
pub fn propose(shape: &Shape, reach: f64) -> Vec<Edit> {
    let mut out = propose_removals(shape);
    out.extend(propose_completions(shape, reach));
    out
}

/// Removals: an editable part with a twin among the other boxes.
pub fn propose_removals(shape: &Shape) -> Vec<Edit> {
    let Some(h) = &shape.hierarchy else {
        return Vec::new();
    };
    let parents = h.parents();
    let placed: Vec<(usize, Obb)> = shape.placed_boxes().iter().map(|b| (b.part, b.obb)).collect();
    let mut out = Vec::new();
    for id in h.post_order() {
        let Node::Leaf { part } = h.nodes[id] else {
            continue;
        };
        if !editable(h, &parents, id) {
            continue;
        }
        let b = shape.parts[part].obb;
        let twin = placed
            .iter()
            .filter(|&&(q, _)| q != part)
            .map(|(_, o)| dissimilarity(&b, o))
            .fold(f64::INFINITY, f64::min);
        if twin < DUPLICATE_DISSIMILARITY {
            out.push(Edit {
                kind: EditKind::Remove { part },
                evidence: 1.0 - twin,
            });
        }
    }
    out
}

/// A slab this thin (its thinnest side over its middle one) can be stacked on another.
pub const SLAB_THINNESS: f64 = 0.35;

/// Stacked slabs of different sources this close along their thin axis (relative to the shape
/// diagonal) do one job.
pub const STACK_GAP: f64 = 0.05;

/// Slabs smaller than this (footprint diagonal relative to the shape diagonal) are details.
pub const STACK_MIN_SIZE: f64 = 0.25;

/// Stacked slabs narrower than this share of the other's width (middle side) do different jobs
/// (a strip or rail along a seat, tilted onto it by noise, is not a second seat).
pub const STACK_WIDTH_RATIO: f64 = 0.3;

/// A slab thinner than this share of the other's thickness is a panel: such a pair is stacked
/// only when the panel is sunk in the thick slab or lies wholly over a slab of at least half its
/// footprint (a panel beside or along a seat of the same chair stays).
pub const STACK_PANEL_RATIO: f64 = 0.2;

/// Two parts of different sources that do one part's job: slabs (a seat, a back) lying on
/// each other, thin axes parallel, within [`STACK_GAP`] of each other, the smaller footprint
/// mostly over the larger (a chair's seat and the other chair's seat that came along with its
/// legs). Each pair is proposed twice, removing either part; evidence is the share of the
/// smaller footprint covered. Composition lets the energy decide which of the two goes.
/// Also proposed: removing a part buried in a larger part of another source (evidence: the
/// share of its volume inside).
/// Pairs for which `expected(p, q)` holds are left alone (a slab standing in for one that
/// lay on the other in its own source: a cushion on a seat plate).
pub fn propose_stacked(
    shape: &Shape,
    source_of: Option<&[usize]>,
    expected: &dyn Fn(usize, usize) -> bool,
) -> Vec<Edit> {
    let Some(h) = &shape.hierarchy else {
        return Vec::new();
    };
    let groups = source_groups(shape, source_of);
    let mut source = vec![usize::MAX; shape.parts.len()];
    for (g, parts) in groups.iter().enumerate() {
        for &p in parts {
            source[p] = g;
        }
    }
    let parents = h.parents();
    let removable: Vec<bool> = (0..shape.parts.len())
        .map(|p| leaf_of(h, p).is_some_and(|l| editable(h, &parents, l)))
        .collect();
    let diag = shape.diagonal().max(1e-12);
    let slab = |b: &Obb| -> Option<(usize, f64, f64, f64)> {
        let mut order = [0usize, 1, 2];
        order.sort_by(|&i, &j| b.lengths[i].total_cmp(&b.lengths[j]));
        let (t, m, l) = (b.lengths[order[0]], b.lengths[order[1]], b.lengths[order[2]]);
        (t <= SLAB_THINNESS * m && (m * m + l * l).sqrt() >= STACK_MIN_SIZE * diag).then_some((
            order[0],
            m * l,
            m,
            t,
        ))
    };
    let mut out = Vec::new();
    for p in 0..shape.parts.len() {
        for q in p + 1..shape.parts.len() {
            if source[p] == source[q] || source[p] == usize::MAX || source[q] == usize::MAX || expected(p, q)
            {
                continue;
            }
            let (a, b) = (shape.parts[p].obb, shape.parts[q].obb);
            let (Some((ta, area_a, width_a, thin_a)), Some((tb, area_b, width_b, thin_b))) =
                (slab(&a), slab(&b))
            else {
                continue;
            };
            if width_a.min(width_b) < STACK_WIDTH_RATIO * width_a.max(width_b) {
                continue;
            }
            let n = a.axes[ta];
            // A panel against a much thicker slab: stacked only when sunk in the slab (its
            // centre within the slab's thickness) or wholly over a slab of its own size.
            let panel = thin_a.min(thin_b) < STACK_PANEL_RATIO * thin_a.max(thin_b);
            let sunk = n.dot(&(b.center - a.center)).abs() < 0.5 * thin_a.max(thin_b);
            if n.dot(&b.axes[tb]).abs() < 0.9 {
                continue;
            }
            let gap = n.dot(&(b.center - a.center)).abs() - 0.5 * (a.lengths[ta] + b.lengths[tb]);
            if gap > STACK_GAP * diag {
                continue;
            }
            // b's footprint in a's frame, over a's.
            let local: Vec<Vec3> = b.corners().iter().map(|c| a.to_local(c)).collect();
            let mut covered = 1.0;
            for k in (0..3).filter(|&k| k != ta) {
                let lo = local.iter().map(|v| v[k]).fold(f64::INFINITY, f64::min);
                let hi = local.iter().map(|v| v[k]).fold(f64::NEG_INFINITY, f64::max);
                let h = a.lengths[k] * 0.5;
                covered *= (hi.min(h) - lo.max(-h)).max(0.0);
            }
            let evidence = (covered / area_a.min(area_b).max(1e-12)).min(1.0);
            if panel && !sunk && (evidence < 0.95 || area_a.min(area_b) < 0.5 * area_a.max(area_b)) {
                continue;
            }
            for part in [p, q] {
                if removable[part] {
                    out.push(Edit {
                        kind: EditKind::Remove { part },
                        evidence,
                    });
                }
            }
        }
    }
    // A part of one source buried in a larger part of another (a seat rail that stood inside
    // its own thick seat, now inside the other chair's): its job is done by the larger one.
    for p in 0..shape.parts.len() {
        if !removable[p] || source[p] == usize::MAX {
            continue;
        }
        let a = shape.parts[p].obb;
        let buried = (0..shape.parts.len())
            .filter(|&q| q != p && source[q] != source[p] && source[q] != usize::MAX && !expected(p, q))
            .filter(|&q| shape.parts[q].obb.volume() > a.volume())
            .map(|q| overlap_volume(&a, &shape.parts[q].obb) / a.volume().max(1e-12))
            .fold(0.0, f64::max);
        if buried >= BURIED_SHARE {
            out.push(Edit {
                kind: EditKind::Remove { part: p },
                evidence: buried.min(1.0),
            });
        }
    }
    out
}

/// A part with at least this share of its volume inside a larger part of another source is
/// buried in it ([`propose_stacked`]).
pub const BURIED_SHARE: f64 = 0.7;

/// Completions: a symmetry that maps most of its boxes onto boxes, and a box whose image lands
/// in free space (see [`propose`] for `reach`).
pub fn propose_completions(shape: &Shape, reach: f64) -> Vec<Edit> {
    if shape.hierarchy.is_none() {
        return Vec::new();
    }
    let placed: Vec<(usize, Obb)> = shape.placed_boxes().iter().map(|b| (b.part, b.obb)).collect();
    let mut out = Vec::new();
    let diag = shape.diagonal();
    let offer = |out: &mut Vec<Edit>, source: usize, symmetry: Symmetry, evidence: f64| {
        let m = symmetry.apply(&placed[source].1, 1);
        let crowded = slot_taken(&m, placed.iter().map(|(_, o)| o), diag, &symmetry);
        // Two sources mapping to the same spot make one proposal, the better supported.
        let seen = out.iter_mut().find(|e| match &e.kind {
            EditKind::Complete {
                source: s,
                symmetry: p,
            } => p.apply(&placed[*s].1, 1).corner_distance(&m) < reach,
            _ => false,
        });
        // A rotation's completion fills an orbit (the group the source had); a reflection
        // landing in the same slot takes its place only when the members look the same turned
        // in place (the square-set legs of a stool: mirrored pairs in the datasets).
        let is_turn = matches!(symmetry, Symmetry::Rotate { .. });
        match seen {
            Some(e) => {
                let replaces = match e.kind {
                    EditKind::Complete {
                        source: s,
                        symmetry: turn @ Symmetry::Rotate { .. },
                    } if !is_turn => {
                        let b = &placed[s].1;
                        let mut turned = turn.apply(b, 1);
                        turned.center = b.center;
                        dissimilarity(&turned, b) <= TWIN_DISSIMILARITY && e.evidence <= evidence
                    }
                    _ => e.evidence < evidence,
                };
                if replaces {
                    *e = Edit {
                        kind: EditKind::Complete { source, symmetry },
                        evidence,
                    };
                }
            }
            None if !crowded => out.push(Edit {
                kind: EditKind::Complete { source, symmetry },
                evidence,
            }),
            None => {}
        }
    };
    let boxes: Vec<Obb> = placed.iter().map(|(_, b)| *b).collect();
    for (source, symmetry, evidence) in orbit_gaps(&boxes, reach) {
        offer(&mut out, source, symmetry, evidence);
    }
    let landing = Landing::new(&boxes);
    let planes: Vec<(Symmetry, Vec<bool>)> = reflection_planes(shape, reach)
        .into_iter()
        .map(|plane| {
            let matched = boxes
                .iter()
                .map(|b| landing.any(&plane.apply(b, 1), reach))
                .collect();
            (plane, matched)
        })
        .collect();
    // Only the shape's own symmetry is completed: the plane that already maps the most boxes
    // onto boxes. (A chair is nearly front-back symmetric too, all but its back; completing
    // that plane would put a second back in front.)
    let hits = |m: &[bool]| m.iter().filter(|&&x| x).count();
    let most = planes.iter().map(|(_, m)| hits(m)).max().unwrap_or(0);
    for (plane, matched) in planes.iter().filter(|(_, m)| hits(m) == most) {
        // Share of the boxes the plane maps onto boxes once the image is added (the source
        // and its image then match): 1 when the part was the only hole in the symmetry.
        let coverage = ((most + 2) as f64 / (boxes.len() + 1) as f64).min(1.0);
        for source in (0..boxes.len()).filter(|&i| !matched[i]) {
            offer(&mut out, source, *plane, coverage);
        }
    }
    out
}

/// Whether a new box `m` would stand where a part already is: a twin, any box centred within
/// [`SLOT_NEAR`], a box overlapping it much, or a part like it close by (a missing leg's slot
/// is a leg spacing away from the other legs).
/// The last slot of a rotational orbit (`symmetry` a rotation) is taken only by a box like the
/// new one: the turn that maps every member onto the next already places it, and the wheels
/// and legs of a swivel base stand inside and close to each other's boxes.
fn slot_taken<'a>(m: &Obb, boxes: impl IntoIterator<Item = &'a Obb>, diag: f64, symmetry: &Symmetry) -> bool {
    let orbit = matches!(symmetry, Symmetry::Rotate { .. });
    boxes.into_iter().any(|o| {
        dissimilarity(m, o) < TWIN_DISSIMILARITY
            || (m.center - o.center).norm() < SLOT_NEAR * diag
            || if orbit {
                alike(m, o, diag) && overlap_ratio(m, o) > MIRROR_MAX_OVERLAP
            } else {
                overlap_ratio(m, o) > MIRROR_MAX_OVERLAP
                    || ((m.center - o.center).norm() < SLOT_SPACING * diag && alike(m, o, diag))
            }
    })
}

/// Symmetry completions found within each source of a fresh composition: `source_of` gives
/// each part's source; without it the two groups under the root are taken for the sources (as
/// assembly joins two sources and StructMerge builds its inputs). A source's own parts keep
/// their places relative to each other when the sources are only roughly placed, so a hole in
/// its symmetry shows there before any adjustment. The slot must be free in the whole shape.
/// Indices and evidence as [`propose`]'s, evidence from the source alone.
pub fn propose_within_groups(shape: &Shape, reach: f64, source_of: Option<&[usize]>) -> Vec<Edit> {
    let Some(h) = &shape.hierarchy else {
        return Vec::new();
    };
    let groups = source_groups(shape, source_of);
    let placed = shape.placed_boxes();
    let boxes: Vec<Obb> = placed.iter().map(|b| b.obb).collect();
    let diag = shape.diagonal();
    let mut out = Vec::new();
    for parts in groups {
        // Three boxes at least (a pair with an implied mirror counts its instance).
        if placed.iter().filter(|b| parts.contains(&b.part)).count() < 3 {
            continue;
        }
        let Some(sub_h) = induced_hierarchy(h, &parts) else {
            continue;
        };
        let sub = Shape::new(
            shape.id.clone(),
            parts.iter().map(|&p| shape.parts[p].clone()).collect(),
            Some(sub_h),
        );
        let sub_placed = sub.placed_boxes();
        for e in propose_completions(&sub, reach) {
            let EditKind::Complete { source, symmetry } = e.kind else {
                continue;
            };
            let b = &sub_placed[source];
            let Some(at) = placed
                .iter()
                .position(|q| q.part == parts[b.part] && q.instance == b.instance)
            else {
                continue;
            };
            if slot_taken(&symmetry.apply(&boxes[at], 1), &boxes, diag, &symmetry) {
                continue;
            }
            out.push(Edit {
                kind: EditKind::Complete { source: at, symmetry },
                evidence: e.evidence,
            });
        }
    }
    out
}

/// The parts of each source of a composition: `source_of` gives each part's source; without
/// it (or with a wrong length) the two groups under the root are taken for the sources (as
/// assembly joins two sources and StructMerge builds its inputs). Empty without a hierarchy
/// or an adjacency root.
pub fn source_groups(shape: &Shape, source_of: Option<&[usize]>) -> Vec<Vec<usize>> {
    match source_of {
        Some(of) if of.len() == shape.parts.len() => {
            let n = of.iter().copied().max().map_or(0, |m| m + 1);
            (0..n)
                .map(|g| (0..of.len()).filter(|&p| of[p] == g).collect())
                .collect()
        }
        _ => match &shape.hierarchy {
            Some(h) => match h.nodes[h.root] {
                Node::Adj { left, right } => vec![h.all_parts(left), h.all_parts(right)],
                _ => Vec::new(),
            },
            None => Vec::new(),
        },
    }
}

/// Rotational arrangements with one member missing (the legs of a swivel base): alike boxes at
/// the same height and distance from a vertical axis, spaced by multiples of 2 pi / k, with k - 1
/// of the k slots filled and each member's rotation by one step landing on the next. The axis is
/// tried through the centre of every box and of the bounds. Returns (source, one-step rotation
/// that takes the source into the empty slot, evidence).
fn orbit_gaps(boxes: &[Obb], reach: f64) -> Vec<(usize, Symmetry, f64)> {
    let Some((lo, hi)) = crate::geom::obb::bounds_of(boxes) else {
        return Vec::new();
    };
    let diag = (hi - lo).norm().max(1e-12);
    let mut axes: Vec<Vec3> = boxes.iter().map(|b| b.center).collect();
    axes.push((lo + hi) * 0.5);
    let mut unique: Vec<Vec3> = Vec::new();
    for a in axes {
        if !unique
            .iter()
            .any(|u| ((u.x - a.x).powi(2) + (u.z - a.z).powi(2)).sqrt() < 0.02 * diag)
        {
            unique.push(a);
        }
    }
    let alike = |a: &Obb, b: &Obb| alike(a, b, diag);
    let mut out = Vec::new();
    for axis in unique {
        let polar: Vec<(f64, f64)> = boxes
            .iter()
            .map(|b| {
                let (dx, dz) = (b.center.x - axis.x, b.center.z - axis.z);
                ((dx * dx + dz * dz).sqrt(), dz.atan2(dx))
            })
            .collect();
        let mut grouped = vec![false; boxes.len()];
        for i in 0..boxes.len() {
            if grouped[i] || polar[i].0 < 0.05 * diag {
                continue;
            }
            let members: Vec<usize> = (0..boxes.len())
                .filter(|&j| {
                    !grouped[j]
                        && alike(&boxes[i], &boxes[j])
                        && (polar[j].0 - polar[i].0).abs() < 0.15 * polar[i].0 + 0.02 * diag
                        && (boxes[j].center.y - boxes[i].center.y).abs() < 0.05 * diag
                })
                .collect();
            for &j in &members {
                grouped[j] = true;
            }
            if members.len() < 2 {
                continue;
            }
            let mut by_angle = members.clone();
            by_angle.sort_by(|&a, &b| polar[a].1.total_cmp(&polar[b].1));
            let m = by_angle.len();
            let gaps: Vec<f64> = (0..m)
                .map(|t| {
                    let (a, b) = (polar[by_angle[t]].1, polar[by_angle[(t + 1) % m]].1);
                    let g = b - a;
                    if t + 1 == m {
                        g + std::f64::consts::TAU
                    } else {
                        g
                    }
                })
                .collect();
            let step = gaps.iter().copied().fold(f64::INFINITY, f64::min);
            let k = (std::f64::consts::TAU / step).round() as usize;
            if !(3..=8).contains(&k) || k != m + 1 {
                continue;
            }
            let unit = std::f64::consts::TAU / k as f64;
            let tol = 12f64.to_radians();
            let slots: Vec<usize> = gaps.iter().map(|g| (g / unit).round() as usize).collect();
            if slots.iter().sum::<usize>() != k
                || gaps
                    .iter()
                    .zip(&slots)
                    .any(|(g, &n)| (g - n as f64 * unit).abs() > tol)
            {
                continue;
            }
            let Some(hole) = slots.iter().position(|&n| n == 2) else {
                continue;
            };
            // The turn that takes a member to the next one by angle (the sign of the rotation
            // about +y is fixed by trying both directions on the first pair).
            let rotation = |sign: f64| Symmetry::Rotate {
                axis: Vec3::y() * sign,
                point: Vec3::new(axis.x, 0.0, axis.z),
                count: k as u32,
            };
            let next = |t: usize| by_angle[(t + 1) % m];
            let consistent = |r: &Symmetry| {
                (0..m)
                    .filter(|&t| t != hole)
                    .all(|t| lands_on(&r.apply(&boxes[by_angle[t]], 1), &boxes[next(t)], reach))
            };
            let Some(turn) = [1.0, -1.0].into_iter().map(rotation).find(|r| consistent(r)) else {
                continue;
            };
            // Share of the boxes at the orbit's height that the turn maps onto boxes once the
            // slot is filled (the k members, and boxes it leaves in place such as a column).
            let (ylo, yhi) = members.iter().fold((f64::MAX, f64::MIN), |(a, b), &j| {
                (a.min(boxes[j].center.y), b.max(boxes[j].center.y))
            });
            let band: Vec<usize> = (0..boxes.len())
                .filter(|&j| boxes[j].center.y >= ylo - 0.05 * diag && boxes[j].center.y <= yhi + 0.05 * diag)
                .collect();
            let still = band
                .iter()
                .filter(|&&j| {
                    let image = turn.apply(&boxes[j], 1);
                    !members.contains(&j) && boxes.iter().any(|o| lands_on(&image, o, reach))
                })
                .count();
            let evidence = (k + still) as f64 / (band.len() + 1) as f64;
            out.push((by_angle[hole], turn, evidence.min(1.0)));
        }
    }
    out
}

/// The shape with `edit` made. A removed part's hierarchy is the one the other parts induce.
/// A mirrored editable part becomes the generator of a new reflection group whose explicit copy
/// is the new part; any other completion (a rotation step, a source that is a copy, an implied
/// instance or a part inside a group) gets the new part as a sibling of the source's leaf or
/// of the outermost group it belongs to. The new part has no provenance (it is
/// synthesised) and no mesh (geometry is retrieved for it).
pub fn apply(shape: &Shape, edit: &Edit) -> Result<Shape> {
    let h = shape
        .hierarchy
        .as_ref()
        .ok_or_else(|| Error::invalid("composition", "shape has no hierarchy"))?;
    let mut out = match edit.kind {
        EditKind::Remove { part } => {
            let keep: Vec<usize> = (0..shape.parts.len()).filter(|&p| p != part).collect();
            let hierarchy = induced_hierarchy(h, &keep)
                .ok_or_else(|| Error::invalid("structural edit", "no parts left"))?;
            let mut s = shape.clone();
            s.parts = keep.iter().map(|&p| shape.parts[p].clone()).collect();
            s.hierarchy = Some(hierarchy);
            s
        }
        EditKind::Complete {
            source,
            symmetry: plane,
        } => {
            let placed = shape.placed_boxes();
            let from = placed
                .get(source)
                .ok_or_else(|| Error::invalid("structural edit", format!("no placed box {source}")))?;
            let part = from.part;
            let mut s = shape.clone();
            let original = &shape.parts[part];
            s.parts.push(Part {
                obb: plane.apply(&from.obb, 1),
                label: original.label.clone(),
                mesh: None,
                provenance: None,
            });
            let copy = s.parts.len() - 1;
            let parents = h.parents();
            let mut nh = h.clone();
            // The part's own leaf, or (for a copy) the group holding it.
            let mut at = match leaf_of(h, part) {
                Some(leaf) => leaf,
                None => (0..h.nodes.len())
                    .find(|&id| matches!(&h.nodes[id], Node::Sym { copies, .. } if copies.contains(&part)))
                    .ok_or_else(|| {
                        Error::invalid("structural edit", format!("part {part} is not in the hierarchy"))
                    })?,
            };
            // A reflection of a part with a leaf of its own becomes a group of two; a rotation
            // step that fills the last slot of an orbit of such parts makes the orbit a group.
            let reflect = matches!(plane, Symmetry::Reflect { .. });
            let orbit = match (plane, from.instance) {
                (Symmetry::Rotate { .. }, 0) => rotation_group(h, &s.boxes(), part, copy, &plane),
                _ => None,
            };
            if let Some(grouped) = orbit {
                nh = grouped;
            } else if reflect
                && from.instance == 0
                && matches!(h.nodes[at], Node::Leaf { .. })
                && editable(h, &parents, at)
            {
                // The datasets' mirrored pairs: the normal's largest component positive, the
                // generator on the negative side (the form the prior learned).
                let (generator, mirrored, plane) = match plane {
                    Symmetry::Reflect { normal, point } => {
                        let normal = if normal.amax() == -normal.min() {
                            -normal
                        } else {
                            normal
                        };
                        let behind = normal.dot(&(from.obb.center - point)) <= 0.0;
                        let plane = Symmetry::Reflect { normal, point };
                        if behind {
                            (part, copy, plane)
                        } else {
                            (copy, part, plane)
                        }
                    }
                    other => (part, copy, other),
                };
                let moved = nh.push(Node::Leaf { part: generator });
                nh.nodes[at] = Node::Sym {
                    child: moved,
                    symmetry: plane,
                    copies: vec![mirrored],
                };
                let boxes = s.boxes();
                join_sibling_group(&mut nh, at, &boxes, shape.diagonal());
            } else {
                // Climb to the outermost group the source belongs to.
                at = outermost_group(h, &parents, at);
                if matches!(h.nodes[at], Node::Leaf { .. }) && h.under_explicit_copies(&parents, at) {
                    return Err(Error::invalid("structural edit", "no place for the new part"));
                }
                let moved = nh.push(nh.nodes[at].clone());
                let leaf = nh.push(Node::Leaf { part: copy });
                nh.nodes[at] = Node::Adj {
                    left: moved,
                    right: leaf,
                };
            }
            s.hierarchy = Some(nh.compacted());
            s
        }
        EditKind::Support { ref nodes, plane } => {
            let mut s = shape.clone();
            let mut nh = h.clone();
            let no = |why: &str| Error::invalid("structural edit", why.to_string());
            for &at in nodes {
                if at >= h.nodes.len() {
                    return Err(no("no such node"));
                }
                // The datasets' legs: a reflection of one side's legs (front and rear under an
                // adjacency node), never a reflection of a reflection. So the legs under the
                // group's generator get mirrored partners beside them, inside the group.
                let (inner, group) = match &h.nodes[at] {
                    Node::Sym {
                        child,
                        symmetry,
                        copies,
                    } => (*child, Some((*symmetry, copies.clone()))),
                    _ => (at, None),
                };
                if h.post_order_from(inner)
                    .iter()
                    .any(|&k| matches!(h.nodes[k], Node::Sym { .. }))
                {
                    return Err(no("the legs are a nested symmetry group"));
                }
                let mirror_of = |p: usize, parts: &mut Vec<Part>| {
                    let original = &shape.parts[p];
                    parts.push(Part {
                        obb: plane.apply(&original.obb, 1),
                        label: original.label.clone(),
                        mesh: None,
                        provenance: None,
                    });
                    parts.len() - 1
                };
                let generators = h.all_parts(inner);
                let mut map = std::collections::HashMap::new();
                for &p in &generators {
                    let q = mirror_of(p, &mut s.parts);
                    map.insert(p, q);
                }
                let mirrored = h.graft_into(inner, &mut nh, &|p| map.get(&p).copied().unwrap_or(p));
                let kept = nh.push(h.nodes[inner].clone());
                match group {
                    None => {
                        nh.nodes[at] = Node::Adj {
                            left: kept,
                            right: mirrored,
                        };
                    }
                    Some((symmetry, copies)) => {
                        let g = generators.len();
                        if g == 0 || copies.len() % g != 0 {
                            return Err(no("a symmetry group's copies do not match its generator"));
                        }
                        // Copies are listed instance by instance, in the generator's part order:
                        // each instance's mirrored copies follow its own.
                        let mut new_copies = Vec::with_capacity(2 * copies.len());
                        for instance in copies.chunks(g) {
                            new_copies.extend_from_slice(instance);
                            for &c in instance {
                                let q = mirror_of(c, &mut s.parts);
                                new_copies.push(q);
                            }
                        }
                        let child = nh.push(Node::Adj {
                            left: kept,
                            right: mirrored,
                        });
                        nh.nodes[at] = Node::Sym {
                            child,
                            symmetry,
                            copies: new_copies,
                        };
                    }
                }
            }
            s.hierarchy = Some(nh.compacted());
            s
        }
    };
    out.id = shape.id.clone();
    out.validate()?;
    Ok(out)
}

/// Ground groups this far (relative to the diagonal) on the near side of the plane at least
/// are mirrored; closer, their image would land on them.
const SUPPORT_NEAR_SIDE: f64 = 0.05;

/// A leg ends at most this far (relative to the diagonal) above the top of the part it carries.
const SUPPORT_LEG_RISE: f64 = 0.15;

/// A leg is at least this many times taller than it is deep along the tipping direction.
const SUPPORT_LEG_RATIO: f64 = 1.5;

/// A support completion ([`EditKind::Support`]) for a shape whose centre of mass is not over
/// its support polygon (corners within `ground_tolerance` of the diagonal of the lowest point,
/// as [`crate::geom::support::support_with`] counts them): the legs resting on the ground
/// (groups ending below the top of the part they carry), all on the side the shape tips away
/// from, mirrored across a plane through the centre of the
/// part they carry (the seat), or else through the centre of mass; the plane is normal to the
/// tipping direction snapped to the shape's front-back axis (horizontal and perpendicular to
/// its bilateral reflection plane). Legs are upright boxes touching the carried part, off the
/// bilateral plane (a central column is not one of a pair); a shape without a bilateral
/// reflection group, or made of parts of one source shape only (by provenance), gets none.
/// Proposed only when the shape then stands and no image lands on an existing box; evidence 1
/// (the physics' verdict). A shape that stands, tips
/// sideways, or rests on a group that spans the plane (a sled's runners, a swivel base) gets
/// none.
pub fn propose_support(shape: &Shape, ground_tolerance: f64) -> Option<Edit> {
    use crate::geom::support::support_with;
    let h = shape.hierarchy.as_ref()?;
    let placed = shape.placed_boxes();
    let boxes: Vec<Obb> = placed.iter().map(|b| b.obb).collect();
    if boxes.is_empty() || support_with(&boxes, ground_tolerance).stands {
        return None;
    }
    let diag = shape.diagonal().max(1e-12);
    let floor = boxes.iter().map(|b| b.aabb().0.y).fold(f64::INFINITY, f64::min);
    let on_ground: Vec<usize> = (0..boxes.len())
        .filter(|&i| boxes[i].aabb().0.y <= floor + ground_tolerance * diag)
        .collect();
    let mass: f64 = boxes.iter().map(|b| b.volume()).sum::<f64>().max(1e-300);
    let com = boxes.iter().map(|b| b.center * b.volume()).sum::<Vec3>() / mass;
    let feet = on_ground.iter().map(|&i| boxes[i].center).sum::<Vec3>() / on_ground.len() as f64;
    let tip = Vec3::new(com.x - feet.x, 0.0, com.z - feet.z);
    if tip.norm() < 1e-9 * diag {
        return None;
    }
    // Without a bilateral reflection there are no pairs of legs to complete (a swivel base).
    let (front, bilateral) = front_back_axis(h)?;
    let n = if front.dot(&tip) >= 0.0 { front } else { -front };
    // Tipping sideways is not a missing pair of front or rear legs.
    if n.dot(&tip) < 0.5 * tip.norm() {
        return None;
    }
    // The groups holding the ground boxes: each part's outermost symmetry group.
    let parents = h.parents();
    let mut nodes: Vec<NodeId> = Vec::new();
    for &i in &on_ground {
        let part = placed[i].part;
        let at = leaf_of(h, part).or_else(|| {
            (0..h.nodes.len())
                .find(|&id| matches!(&h.nodes[id], Node::Sym { copies, .. } if copies.contains(&part)))
        })?;
        let at = outermost_group(h, &parents, at);
        if !nodes.contains(&at) {
            nodes.push(at);
        }
    }
    let under = |id: NodeId| -> Vec<Obb> { shape.placed_boxes_under(id).iter().map(|b| b.obb).collect() };
    let group_boxes: Vec<Obb> = nodes.iter().flat_map(|&id| under(id)).collect();
    // A swivel base turns about its own axis; its legs are complete.
    let turns = |id: NodeId| {
        h.post_order_from(id).iter().any(|&k| {
            matches!(
                h.nodes[k],
                Node::Sym {
                    symmetry: Symmetry::Rotate { .. },
                    ..
                }
            )
        })
    };
    if nodes.iter().any(|&id| turns(id)) {
        return None;
    }
    // The part the ground groups carry: the widest box touching them from above.
    let tol = 0.02 * diag;
    let carried = (0..boxes.len())
        .filter(|&i| !on_ground.contains(&i) && !group_boxes.iter().any(|g| g == &boxes[i]))
        .filter(|&i| {
            group_boxes
                .iter()
                .any(|g| crate::geom::contact::box_distance(g, &boxes[i]) < tol)
        })
        .max_by(|&a, &b| {
            let area = |i: usize| {
                let (lo, hi) = boxes[i].aabb();
                (hi.x - lo.x) * (hi.z - lo.z)
            };
            area(a).total_cmp(&area(b))
        });
    // Only legs are mirrored: groups that end at most a little above the part they carry
    // (front legs often rise into the arms; a back panel reaching the floor is not a leg).
    let carried = carried?;
    let top = boxes[carried].aabb().1.y + SUPPORT_LEG_RISE * diag;
    // A central column is not one of a pair of legs.
    let on_the_midplane = |b: &Obb| match bilateral {
        Symmetry::Reflect { normal, point } => {
            normal.dot(&(b.center - point)).abs() < SUPPORT_NEAR_SIDE * diag
        }
        _ => false,
    };
    // Legs stand upright, taller than deep along the tipping direction (a runner on the floor
    // or a slanted panel is not mirrored), and hold the part they carry (a swivel base's feet
    // hold its column).
    let leg_like = |b: &Obb| {
        let (lo, hi) = b.aabb();
        let extent = (0..3)
            .map(|k| b.axes[k].dot(&n).abs() * b.lengths[k])
            .sum::<f64>();
        hi.y - lo.y >= SUPPORT_LEG_RATIO * extent
            && hi.y <= top
            && crate::geom::contact::box_distance(b, &boxes[carried]) < tol
            && !on_the_midplane(b)
    };
    let (nodes, group_boxes): (Vec<NodeId>, Vec<Obb>) = {
        let legs: Vec<NodeId> = nodes
            .into_iter()
            .filter(|&id| under(id).iter().all(leg_like))
            .collect();
        let boxes = legs.iter().flat_map(|&id| under(id)).collect();
        (legs, boxes)
    };
    if nodes.is_empty() {
        return None;
    }
    // A noisy or displaced copy of one chair tips, but lacks nothing: only a merge of parts of
    // two or more source shapes is completed (the legs of either: a cut may leave a chair its
    // front legs alone).
    let source_of = |p: usize| shape.parts[p].provenance.as_ref().map(|v| v.shape.as_str());
    let seat_source = source_of(placed[carried].part)?;
    let merged = (0..shape.parts.len()).any(|p| source_of(p).is_some_and(|s| s != seat_source));
    if !merged {
        return None;
    }
    let points = [boxes[carried].center, com];
    for point in points {
        // Every leg group wholly on the near side, so its image lands on the far side.
        if group_boxes
            .iter()
            .any(|g| n.dot(&(g.center - point)) > -SUPPORT_NEAR_SIDE * diag)
        {
            continue;
        }
        let plane = Symmetry::Reflect { normal: n, point };
        let lands_on_a_part = group_boxes.iter().any(|g| {
            let m = plane.apply(g, 1);
            boxes.iter().any(|o| {
                dissimilarity(&m, o) < TWIN_DISSIMILARITY || overlap_ratio(&m, o) > MIRROR_MAX_OVERLAP
            })
        });
        if lands_on_a_part {
            continue;
        }
        let edit = Edit {
            kind: EditKind::Support {
                nodes: nodes.clone(),
                plane,
            },
            evidence: 1.0,
        };
        let Ok(trial) = apply(shape, &edit) else {
            continue;
        };
        let after: Vec<Obb> = trial.placed_boxes().iter().map(|b| b.obb).collect();
        if support_with(&after, ground_tolerance).stands {
            return Some(edit);
        }
    }
    None
}

/// The horizontal axis perpendicular to the shape's bilateral reflection plane (the reflection
/// group with a horizontal normal covering the most parts), and that reflection; `None` without
/// one.
fn front_back_axis(h: &Hierarchy) -> Option<(Vec3, Symmetry)> {
    let bilateral = h
        .post_order()
        .into_iter()
        .filter_map(|id| match h.nodes[id] {
            Node::Sym {
                symmetry: symmetry @ Symmetry::Reflect { normal, .. },
                ..
            } if normal.y.abs() < 0.3 => Some((h.all_parts(id).len(), symmetry)),
            _ => None,
        })
        .max_by_key(|(count, _)| *count)?
        .1;
    let Symmetry::Reflect { normal: b, .. } = bilateral else {
        return None;
    };
    let axis = Vec3::new(-b.z, 0.0, b.x);
    (axis.norm() > 1e-9).then(|| (axis.normalize(), bilateral))
}

/// The hierarchy with the orbit of rotation `turn` through part `source` (instance 0) and the
/// new part `new` (instance 1) made one group with explicit copies, as a source's hierarchy has
/// its swivel legs, about the axis through the members' mean: each further instance is the part
/// nearest the source's image, alike and within half its diagonal. The group replaces the
/// members' leaves at their lowest common ancestor. `None` when an instance has no such part
/// or the members are not plain leaves under adjacency nodes up to that ancestor.
fn rotation_group(
    h: &Hierarchy,
    boxes: &[Obb],
    source: usize,
    new: usize,
    turn: &Symmetry,
) -> Option<Hierarchy> {
    let Symmetry::Rotate { axis, count, .. } = *turn else {
        return None;
    };
    let from = &boxes[source];
    let diag = crate::geom::obb::bounds_of(boxes).map(|(lo, hi)| (hi - lo).norm())?;
    let mut members = vec![source, new];
    for k in 2..count {
        let image = turn.apply(from, k);
        let (d, p) = (0..boxes.len())
            .filter(|&p| p != new && !members.contains(&p) && alike(&boxes[p], from, diag))
            .map(|p| (image.corner_distance(&boxes[p]), p))
            .min_by(|a, b| a.0.total_cmp(&b.0))?;
        if d > 0.5 * from.diagonal() {
            return None;
        }
        members.push(p);
    }
    let old: Vec<usize> = members.iter().copied().filter(|&p| p != new).collect();
    let parents = h.parents();
    let leaves: Vec<NodeId> = old.iter().map(|&p| leaf_of(h, p)).collect::<Option<_>>()?;
    let path = |leaf: NodeId| std::iter::successors(Some(leaf), |&id| parents[id]).collect::<Vec<_>>();
    let first = path(leaves[0]);
    let lca = *first
        .iter()
        .find(|&&a| leaves.iter().all(|&l| path(l).contains(&a)))?;
    // Only adjacency between the members' leaves and their common ancestor.
    for &l in &leaves {
        if path(l)
            .iter()
            .skip(1)
            .take_while(|&&a| a != lca)
            .chain(std::iter::once(&lca))
            .any(|&a| !matches!(h.nodes[a], Node::Adj { .. }))
            || h.under_explicit_copies(&parents, l)
        {
            return None;
        }
    }
    let centre = members.iter().map(|&p| boxes[p].center).sum::<Vec3>() / members.len() as f64;
    // Turning the other way about the opposite axis is the same group with its instances in
    // reverse order; the datasets' groups turn about +y (up), so the prior knows that form.
    let (axis, mut order) = if axis.y < 0.0 {
        let mut o = vec![source];
        o.extend(members[1..].iter().rev());
        (-axis, o)
    } else {
        (axis, members.clone())
    };
    // Any member can generate the group; the datasets' generators point from the axis towards
    // -z (all 558 single-part ones of GRASS chairs: within about 50 degrees of it), so the
    // member pointing most that way does.
    let towards_back = |p: usize| {
        let d = boxes[p].center - centre;
        -d.z / (d.x * d.x + d.z * d.z).sqrt().max(1e-12)
    };
    let g = (0..order.len())
        .max_by(|&a, &b| towards_back(order[a]).total_cmp(&towards_back(order[b])))
        .unwrap_or(0);
    order.rotate_left(g);
    let (generator, copies) = (order[0], order[1..].to_vec());
    let symmetry = Symmetry::Rotate {
        axis,
        // At the orbit's height, as the datasets place it (the prior reads the point).
        point: centre,
        count,
    };
    fn copy(
        h: &Hierarchy,
        id: NodeId,
        out: &mut Hierarchy,
        skip: &[usize],
        at: NodeId,
        group: &dyn Fn(&mut Hierarchy) -> NodeId,
    ) -> Option<NodeId> {
        let join = |out: &mut Hierarchy, l: Option<NodeId>, r: Option<NodeId>| match (l, r) {
            (Some(l), Some(r)) => Some(out.push(Node::Adj { left: l, right: r })),
            (one, None) | (None, one) => one,
        };
        match &h.nodes[id] {
            Node::Leaf { part } if skip.contains(part) => None,
            Node::Leaf { part } => Some(out.push(Node::Leaf { part: *part })),
            Node::Adj { left, right } => {
                let l = copy(h, *left, out, skip, at, group);
                let r = copy(h, *right, out, skip, at, group);
                let rest = join(out, l, r);
                if id == at {
                    let g = group(out);
                    join(out, rest, Some(g))
                } else {
                    rest
                }
            }
            Node::Sym {
                child,
                symmetry,
                copies,
            } => {
                let c = copy(h, *child, out, skip, at, group)?;
                Some(out.push(Node::Sym {
                    child: c,
                    symmetry: *symmetry,
                    copies: copies.clone(),
                }))
            }
        }
    }
    let group = |out: &mut Hierarchy| {
        let child = out.push(Node::Leaf { part: generator });
        out.push(Node::Sym {
            child,
            symmetry,
            copies: copies.clone(),
        })
    };
    let mut out = Hierarchy {
        root: 0,
        nodes: vec![],
    };
    out.root = copy(h, h.root, &mut out, &old, lca, &group)?;
    Some(out.compacted())
}

/// Makes a new mirrored pair (group `pair`: one leaf, one copy) part of a sibling group with
/// explicit copies and the same reflection plane (within 5% of the diagonal), as the source's
/// own hierarchy had it: a side of a chair that lost its runner gets it back inside the group
/// of that side, which is the structure the prior learned. The pair's member on the side of the
/// group's generator becomes the generator.
fn join_sibling_group(h: &mut Hierarchy, pair: NodeId, boxes: &[Obb], diag: f64) {
    let parents = h.parents();
    let Some(parent) = parents[pair] else {
        return;
    };
    let Node::Adj { left, right } = h.nodes[parent] else {
        return;
    };
    let other = if left == pair { right } else { left };
    let (
        Node::Sym {
            child: gen,
            symmetry: Symmetry::Reflect { normal, point },
            copies,
        },
        Node::Sym {
            child: pair_gen,
            symmetry: Symmetry::Reflect {
                normal: n2,
                point: p2,
            },
            copies: pair_copies,
        },
    ) = (h.nodes[other].clone(), h.nodes[pair].clone())
    else {
        return;
    };
    if copies.is_empty() || normal.dot(&n2).abs() < 0.95 || normal.dot(&(p2 - point)).abs() > 0.05 * diag {
        return;
    }
    let Node::Leaf { part: source } = h.nodes[pair_gen] else {
        return;
    };
    let Some(&new) = pair_copies.first() else {
        return;
    };
    let side = |c: Vec3| normal.dot(&(c - point)).signum();
    let gen_parts = h.all_parts(gen);
    let gen_centre = gen_parts.iter().map(|&p| boxes[p].center).sum::<Vec3>() / gen_parts.len().max(1) as f64;
    let (g, c) = if side(boxes[source].center) == side(gen_centre) {
        (source, new)
    } else {
        (new, source)
    };
    let leaf = h.push(Node::Leaf { part: g });
    let child = h.push(Node::Adj {
        left: gen,
        right: leaf,
    });
    let mut joined = copies;
    joined.push(c);
    h.nodes[parent] = Node::Sym {
        child,
        symmetry: Symmetry::Reflect { normal, point },
        copies: joined,
    };
}

#[cfg(test)]
mod tests {
    use super::*;

    fn leg(x: f64, z: f64) -> Obb {
        Obb::axis_aligned(Vec3::new(x, 0.25, z), Vec3::new(0.06, 0.5, 0.06))
    }

    /// A seat on legs at the given (x, z) positions, every part a leaf of a chain.
    fn stool(legs: &[(f64, f64)]) -> Shape {
        let mut parts = vec![Part::from_obb(Obb::axis_aligned(
            Vec3::new(0.0, 0.55, 0.0),
            Vec3::new(0.6, 0.1, 0.6),
        ))];
        parts.extend(legs.iter().map(|&(x, z)| Part::from_obb(leg(x, z))));
        let h = Hierarchy::chain(parts.len());
        Shape::new("stool", parts, Some(h))
    }

    /// A chair (y up, bilateral plane x = 0, front +z) whose only legs are a mirrored front
    /// pair: seat, a back rising from the seat's rear edge, `Sym(leg)` at z = `front_z`.
    fn chair_on_front_legs(front_z: f64) -> Shape {
        let parts = vec![
            Part::from_obb(Obb::axis_aligned(
                Vec3::new(0.0, 0.55, 0.0),
                Vec3::new(0.6, 0.1, 0.6),
            )),
            Part::from_obb(Obb::axis_aligned(
                Vec3::new(0.0, 1.0, -0.27),
                Vec3::new(0.6, 0.8, 0.06),
            )),
            Part::from_obb(leg(-0.25, front_z)),
        ];
        let mut h = Hierarchy {
            root: 0,
            nodes: vec![],
        };
        let seat = h.push(Node::Leaf { part: 0 });
        let back = h.push(Node::Leaf { part: 1 });
        let leg = h.push(Node::Leaf { part: 2 });
        let legs = h.push(Node::Sym {
            child: leg,
            symmetry: Symmetry::Reflect {
                normal: Vec3::new(1.0, 0.0, 0.0),
                point: Vec3::zeros(),
            },
            copies: vec![],
        });
        let upper = h.push(Node::Adj {
            left: back,
            right: seat,
        });
        h.root = h.push(Node::Adj {
            left: legs,
            right: upper,
        });
        // Seat and back from chair a, the legs from chair b.
        let mut parts = parts;
        for (i, part) in parts.iter_mut().enumerate() {
            part.provenance = Some(crate::structure::Provenance {
                shape: if i < 2 { "a" } else { "b" }.to_string(),
                part: i,
            });
        }
        Shape::new("front legs", parts, Some(h))
    }

    fn stands(s: &Shape) -> bool {
        let boxes: Vec<Obb> = s.placed_boxes().iter().map(|b| b.obb).collect();
        crate::geom::support::support_with(&boxes, 0.03).stands
    }

    #[test]
    fn a_chair_on_its_front_legs_gets_rear_legs_mirrored_through_the_seat() {
        let s = chair_on_front_legs(0.25);
        assert!(!stands(&s), "the back tips it over");
        let edit = propose_support(&s, 0.03).expect("a support completion");
        let out = apply(&s, &edit).unwrap();
        assert!(stands(&out));
        // Four legs now, the new ones at the rear corners, still one bilateral group over a
        // side's front and rear legs (the datasets' form).
        assert_eq!(out.parts.len(), 4);
        assert!(out.parts[3].provenance.is_none());
        let placed: Vec<Obb> = out.placed_boxes().iter().map(|b| b.obb).collect();
        assert_eq!(placed.len(), 6);
        for (x, z) in [(-0.25, -0.25), (0.25, -0.25), (-0.25, 0.25), (0.25, 0.25)] {
            assert!(
                placed.iter().any(|b| b.corner_distance(&leg(x, z)) < 1e-9),
                "no leg at ({x}, {z}): {placed:?}"
            );
        }
        let h = out.hierarchy.as_ref().unwrap();
        let nested = h.post_order().into_iter().any(|id| match &h.nodes[id] {
            Node::Sym { child, .. } => matches!(h.nodes[*child], Node::Sym { .. }),
            _ => false,
        });
        assert!(!nested, "{h:?}");
    }

    #[test]
    fn no_support_completion_for_a_standing_chair_or_legs_on_the_midplane() {
        let standing = stool(&CORNERS);
        assert!(stands(&standing));
        assert!(propose_support(&standing, 0.03).is_none());
        // A central column in front of the seat's centre is not one of a pair of legs.
        let mut column = chair_on_front_legs(0.25);
        column.parts[2].obb.center.x = 0.0;
        assert!(!stands(&column));
        assert!(propose_support(&column, 0.03).is_none());
        // A chair on its own front legs (one source shape) lacks nothing...
        let mut own = chair_on_front_legs(0.25);
        own.parts[2].provenance.as_mut().unwrap().shape = "a".to_string();
        assert!(propose_support(&own, 0.03).is_none());
        // ... but a merge that kept the seat's own front legs and dropped its rear ones does.
        own.parts[1].provenance.as_mut().unwrap().shape = "b".to_string();
        assert!(propose_support(&own, 0.03).is_some());
    }

    const CORNERS: [(f64, f64); 4] = [(-0.25, -0.25), (0.25, -0.25), (-0.25, 0.25), (0.25, 0.25)];

    #[test]
    fn a_missing_leg_is_proposed_as_the_mirror_of_its_neighbour() {
        let s = stool(&CORNERS[..3]);
        let edits = propose(&s, 0.1);
        let placed = s.placed_boxes();
        let mirrors: Vec<(Obb, f64)> = edits
            .iter()
            .filter_map(|e| match e.kind {
                EditKind::Complete {
                    source,
                    symmetry: plane,
                } => Some((plane.apply(&placed[source].obb, 1), e.evidence)),
                _ => None,
            })
            .collect();
        // Across x (from the back-left leg) and across z (from the front-right one) lead to the
        // same corner: one proposal; with it the symmetry is complete.
        assert_eq!(mirrors.len(), 1, "{edits:?}");
        assert!(mirrors[0].0.corner_distance(&leg(0.25, 0.25)) < 1e-9);
        assert!((mirrors[0].1 - 1.0).abs() < 1e-12);
        let complete = stool(&CORNERS);
        assert!(propose(&complete, 0.1).is_empty());
    }

    /// Group a: a stool missing its front-right leg; group b: a back between two arms,
    /// symmetric in itself, placed `shift` away from where it belongs. Root: adj(a, b).
    fn two_sources(shift: Vec3, extra_b: Option<Obb>) -> Shape {
        let mut s = stool(&CORNERS[..3]);
        let mut b = vec![
            Obb::axis_aligned(Vec3::new(0.0, 0.9, -0.28), Vec3::new(0.6, 0.6, 0.05)),
            Obb::axis_aligned(Vec3::new(-0.3, 0.75, 0.0), Vec3::new(0.05, 0.05, 0.5)),
            Obb::axis_aligned(Vec3::new(0.3, 0.75, 0.0), Vec3::new(0.05, 0.05, 0.5)),
        ];
        b.extend(extra_b);
        let h = s.hierarchy.as_mut().unwrap();
        let mut group = None;
        for o in b {
            s.parts.push(Part::from_obb(Obb {
                center: o.center + shift,
                ..o
            }));
            let leaf = h.push(Node::Leaf {
                part: s.parts.len() - 1,
            });
            group = Some(match group {
                None => leaf,
                Some(g) => h.push(Node::Adj { left: g, right: leaf }),
            });
        }
        let root = h.push(Node::Adj {
            left: h.root,
            right: group.unwrap(),
        });
        h.root = root;
        s
    }

    #[test]
    fn holes_are_found_within_each_source_as_placed() {
        let s = two_sources(Vec3::new(0.3, 0.2, 0.17), None);
        let placed = s.placed_boxes();
        let images = |edits: &[Edit]| -> Vec<Obb> {
            edits
                .iter()
                .filter_map(|e| match e.kind {
                    EditKind::Complete { source, symmetry } => Some(symmetry.apply(&placed[source].obb, 1)),
                    _ => None,
                })
                .collect()
        };
        // Within the sources: the stool's missing leg, and nothing from the (symmetric) arms.
        let within = propose_within_groups(&s, 0.1, None);
        let found = images(&within);
        assert_eq!(found.len(), 1, "{within:?}");
        assert!(found[0].corner_distance(&leg(0.25, 0.25)) < 1e-9);
        assert!((within[0].evidence - 1.0).abs() < 1e-12);
        // Across the displaced sources the shape as a whole offers other holes too.
        let whole = images(&propose(&s, 0.1));
        assert!(
            whole.iter().any(|m| m.corner_distance(&leg(0.25, 0.25)) > 0.1),
            "{whole:?}"
        );
        // A part of the other source already in the slot: no completion.
        let shift = Vec3::new(0.3, 0.2, 0.17);
        let taken = Obb {
            center: leg(0.25, 0.25).center - shift,
            ..leg(0.25, 0.25)
        };
        let s = two_sources(shift, Some(taken));
        assert!(propose_within_groups(&s, 0.1, None).is_empty());
        // Sources given explicitly: the same as the root's groups here.
        let s = two_sources(shift, None);
        let of: Vec<usize> = (0..s.parts.len()).map(|p| usize::from(p >= 4)).collect();
        assert_eq!(propose_within_groups(&s, 0.1, Some(&of)), within);
        // All parts called one source: the displaced groups make other holes.
        let one = vec![0; s.parts.len()];
        assert!(propose_within_groups(&s, 0.1, Some(&one)).len() > 1);
    }

    #[test]
    fn the_fitted_plane_follows_a_shape_off_centre() {
        // A stool moved off the origin, missing a leg: the planes pass through its middle.
        let mut s = stool(&CORNERS[..3]);
        for p in &mut s.parts {
            p.obb.center += Vec3::new(0.4, 0.0, -0.3);
        }
        let planes = reflection_planes(&s, 0.1);
        let offset = |n: Vec3| {
            planes.iter().find_map(|p| match p {
                Symmetry::Reflect { normal, point } if normal.dot(&n).abs() > 0.99 => Some(n.dot(point)),
                _ => None,
            })
        };
        assert!((offset(Vec3::x()).unwrap() - 0.4).abs() < 1e-9);
        assert!((offset(Vec3::z()).unwrap() + 0.3).abs() < 1e-9);
    }

    /// A swivel base: a column and `k` legs around it, leg `skip` left out.
    fn swivel(k: usize, skip: usize) -> Shape {
        let mut parts = vec![Part::from_obb(Obb::axis_aligned(
            Vec3::new(0.0, 0.4, 0.0),
            Vec3::new(0.08, 0.5, 0.08),
        ))];
        for i in (0..k).filter(|&i| i != skip) {
            let a = std::f64::consts::TAU * i as f64 / k as f64;
            let dir = Vec3::new(a.cos(), 0.0, a.sin());
            let side = Vec3::y().cross(&dir);
            parts.push(Part::from_obb(Obb::from_frame(
                dir * 0.3 + Vec3::new(0.0, 0.1, 0.0),
                Vec3::new(0.45, 0.05, 0.06),
                dir,
                side,
            )));
        }
        let h = Hierarchy::chain(parts.len());
        Shape::new("swivel", parts, Some(h))
    }

    #[test]
    fn a_missing_leg_of_a_swivel_base_is_proposed_as_one_more_turn() {
        for k in [3, 5] {
            let s = swivel(k, 1);
            let full = swivel(k, usize::MAX);
            let missing = full.parts[2].obb;
            let placed = s.placed_boxes();
            let boxes: Vec<Obb> = placed.iter().map(|b| b.obb).collect();
            let gaps = orbit_gaps(&boxes, 0.1);
            assert_eq!(gaps.len(), 1, "k = {k}: {gaps:?}");
            let (source, turn, evidence) = gaps[0];
            assert!(matches!(turn, Symmetry::Rotate { count, .. } if count == k as u32));
            assert!(turn.apply(&boxes[source], 1).corner_distance(&missing) < 1e-6);
            // The legs and the column: that level is all symmetric once the leg is back.
            assert!(evidence > 0.7, "{evidence}");
            // Composition gets one proposal for the spot (a reflection may reach it too).
            let at_spot = propose(&s, 0.1)
                .iter()
                .filter(|e| match e.kind {
                    EditKind::Complete { source, symmetry } => {
                        symmetry.apply(&placed[source].obb, 1).corner_distance(&missing) < 1e-6
                    }
                    _ => false,
                })
                .count();
            assert_eq!(at_spot, 1);
            // A complete base asks for nothing.
            let full_boxes: Vec<Obb> = full.placed_boxes().iter().map(|b| b.obb).collect();
            assert!(orbit_gaps(&full_boxes, 0.1).is_empty());
        }
    }

    #[test]
    fn completing_a_swivel_base_makes_its_legs_one_group() {
        for (k, skip) in [(5, 1), (3, 0), (4, 3)] {
            let s = swivel(k, skip);
            let full = swivel(k, usize::MAX);
            let edit = propose(&s, 0.1)
                .into_iter()
                .find(|e| {
                    matches!(
                        e.kind,
                        EditKind::Complete {
                            symmetry: Symmetry::Rotate { .. },
                            ..
                        }
                    )
                })
                .unwrap_or_else(|| panic!("k = {k}: no turn proposed"));
            let out = apply(&s, &edit).unwrap();
            let new = out.parts.len() - 1;
            assert!(out.parts[new].obb.corner_distance(&full.parts[skip + 1].obb) < 1e-6);
            let h = out.hierarchy.as_ref().unwrap();
            let groups: Vec<(Symmetry, Vec<usize>, Vec<usize>)> = h
                .nodes
                .iter()
                .filter_map(|n| match n {
                    Node::Sym {
                        child,
                        symmetry,
                        copies,
                    } => Some((*symmetry, h.all_parts(*child), copies.clone())),
                    _ => None,
                })
                .collect();
            assert_eq!(groups.len(), 1, "k = {k}: {groups:?}");
            let (sym, gens, copies) = &groups[0];
            let Symmetry::Rotate { axis, point, count } = *sym else {
                panic!("{sym:?}")
            };
            // As the datasets have them: about +y, through the legs' height, every leg in it,
            // generated by the leg that points most towards -z.
            assert_eq!(count as usize, k);
            assert!(axis.y > 0.999 && point.y.abs() > 0.09, "{axis:?} {point:?}");
            assert_eq!(gens.len(), 1);
            assert_eq!(copies.len(), k - 1);
            assert!(copies.contains(&new) || gens[0] == new);
            let towards_back = |p: usize| -out.parts[p].obb.center.z / out.parts[p].obb.center.norm();
            for leg in copies {
                assert!(towards_back(gens[0]) >= towards_back(*leg));
            }
            // Instance i of the generator is copy i.
            for (i, &c) in copies.iter().enumerate() {
                let image = sym.apply(&out.parts[gens[0]].obb, i as u32 + 1);
                assert!(
                    image.corner_distance(&out.parts[c].obb) < 1e-6,
                    "k = {k}, instance {}",
                    i + 1
                );
            }
            assert_eq!(out.placed_boxes().len(), k + 1);
        }
    }

    #[test]
    fn a_turn_is_proposed_when_the_last_slot_touches_another_part() {
        // A wheel inside each leg's tip, one wheel gone: its slot lies inside a leg's box, a
        // different part, and the wheels are still a turn short.
        let mut s = swivel(5, usize::MAX);
        let wheel = |l: &Obb| {
            let tip = l.center + l.axes[0] * 0.2;
            Obb::from_frame(tip, Vec3::new(0.05, 0.04, 0.04), l.axes[0], l.axes[1])
        };
        let legs: Vec<Obb> = s.parts[1..].iter().map(|p| p.obb).collect();
        for l in &legs[1..] {
            s.parts.push(Part::from_obb(wheel(l)));
        }
        s.hierarchy = Some(Hierarchy::chain(s.parts.len()));
        let gone = wheel(&legs[0]);
        let placed = s.placed_boxes();
        let found = propose(&s, 0.1).iter().any(|e| match e.kind {
            EditKind::Complete { source, symmetry } => {
                matches!(symmetry, Symmetry::Rotate { .. })
                    && symmetry.apply(&placed[source].obb, 1).corner_distance(&gone) < 1e-6
            }
            _ => false,
        });
        assert!(found);
    }

    #[test]
    fn only_the_shape_s_own_symmetry_is_completed() {
        // A chair: front-back symmetric in everything but its back. No second back in front.
        let chair = |legs: &[(f64, f64)]| {
            let mut s = stool(legs);
            s.parts.push(Part::from_obb(Obb::axis_aligned(
                Vec3::new(-0.28, 0.9, 0.0),
                Vec3::new(0.04, 0.6, 0.6),
            )));
            let n = s.parts.len();
            let h = s.hierarchy.as_mut().unwrap();
            let l = h.push(Node::Leaf { part: n - 1 });
            h.root = h.push(Node::Adj {
                left: h.root,
                right: l,
            });
            s
        };
        assert!(propose(&chair(&CORNERS), 0.1).is_empty());
        let s = chair(&CORNERS[..3]);
        let placed = s.placed_boxes();
        let images: Vec<Obb> = propose(&s, 0.1)
            .iter()
            .filter_map(|e| match e.kind {
                EditKind::Complete { source, symmetry } => Some(symmetry.apply(&placed[source].obb, 1)),
                _ => None,
            })
            .collect();
        assert_eq!(images.len(), 1, "{images:?}");
        assert!(images[0].corner_distance(&leg(0.25, 0.25)) < 1e-9);
    }

    #[test]
    fn a_mirror_is_not_proposed_where_a_box_already_is() {
        // The fourth leg is there but far off its mirror position, next to the third.
        let s = stool(&[CORNERS[0], CORNERS[1], CORNERS[2], (-0.17, 0.25)]);
        let placed = s.placed_boxes();
        for e in propose(&s, 0.05) {
            if let EditKind::Complete {
                source,
                symmetry: plane,
            } = e.kind
            {
                let m = plane.apply(&placed[source].obb, 1);
                assert!(
                    placed
                        .iter()
                        .all(|b| overlap_ratio(&m, &b.obb) <= MIRROR_MAX_OVERLAP),
                    "{e:?}"
                );
            }
        }
    }

    #[test]
    fn a_mirror_landing_near_a_noisy_partner_is_not_a_hole() {
        // Four legs, one of them off its corner and out of shape (box noise): its partners'
        // mirrors land near it, not on it, and it is not like them.
        let mut s = stool(&CORNERS);
        s.parts[4].obb = Obb::axis_aligned(Vec3::new(0.29, 0.25, 0.29), Vec3::new(0.16, 0.22, 0.02));
        let (noisy, slot) = (s.parts[4].obb, leg(0.25, 0.25));
        assert!(!alike(&noisy, &slot, s.diagonal()) && dissimilarity(&noisy, &slot) > TWIN_DISSIMILARITY);
        assert!(
            propose_completions(&s, 0.1).is_empty(),
            "{:?}",
            propose_completions(&s, 0.1)
        );
    }

    #[test]
    fn a_completed_pair_joins_the_group_of_its_side() {
        // A mirrored side frame (a post and a rail at z = -0.3, copies at z = +0.3) and a lone
        // runner at z = +0.3 whose partner is missing.
        let bar = |y: f64, z: f64, len: Vec3| Part::from_obb(Obb::axis_aligned(Vec3::new(0.0, y, z), len));
        let parts = vec![
            bar(0.4, -0.3, Vec3::new(0.05, 0.8, 0.05)),
            bar(0.6, -0.3, Vec3::new(0.6, 0.05, 0.05)),
            bar(0.4, 0.3, Vec3::new(0.05, 0.8, 0.05)),
            bar(0.6, 0.3, Vec3::new(0.6, 0.05, 0.05)),
            bar(0.02, 0.3, Vec3::new(0.7, 0.04, 0.06)),
        ];
        let plane = Symmetry::Reflect {
            normal: Vec3::z(),
            point: Vec3::zeros(),
        };
        let mut h = Hierarchy::chain(2);
        let side = h.root;
        let group = h.push(Node::Sym {
            child: side,
            symmetry: plane,
            copies: vec![2, 3],
        });
        let runner = h.push(Node::Leaf { part: 4 });
        h.root = h.push(Node::Adj {
            left: group,
            right: runner,
        });
        let s = Shape::new("frame", parts, Some(h));
        s.validate().unwrap();
        let edit = Edit {
            kind: EditKind::Complete {
                source: 4,
                symmetry: plane,
            },
            evidence: 1.0,
        };
        let out = apply(&s, &edit).unwrap();
        let h = out.hierarchy.as_ref().unwrap();
        // One group: the new runner (on the generator's side) generates, the old one is its copy.
        assert_eq!(h.type_counts().2, 1, "{h:?}");
        assert!(matches!(h.nodes[h.root], Node::Sym { .. }));
        assert_eq!(h.sym_instances(h.root), vec![(1, 0, 2), (1, 1, 3), (1, 5, 4)]);
        assert!((out.parts[5].obb.center.z + 0.3).abs() < 1e-9);
        assert_eq!(out.placed_boxes().len(), 6);
    }

    #[test]
    fn applying_a_mirror_adds_a_reflection_group_with_a_new_part() {
        let s = stool(&CORNERS[..3]);
        let edit = propose(&s, 0.1)
            .into_iter()
            .find(|e| matches!(e.kind, EditKind::Complete { .. }))
            .unwrap();
        let out = apply(&s, &edit).unwrap();
        assert_eq!(out.parts.len(), 5);
        assert!(out.parts[4].provenance.is_none());
        assert!(out.parts[4].obb.corner_distance(&leg(0.25, 0.25)) < 1e-9);
        let h = out.hierarchy.as_ref().unwrap();
        assert_eq!(h.type_counts().2, 1);
        assert_eq!(out.placed_boxes().len(), 5);
        // The datasets' form: the normal's largest component positive, the generator behind.
        let (normal, point, gen) = h
            .nodes
            .iter()
            .find_map(|n| match n {
                Node::Sym {
                    child,
                    symmetry: Symmetry::Reflect { normal, point },
                    ..
                } => Some((*normal, *point, h.all_parts(*child)[0])),
                _ => None,
            })
            .unwrap();
        assert!(normal.max() > 0.99, "{normal:?}");
        assert!(normal.dot(&(out.parts[gen].obb.center - point)) < 0.0);
        // The old parts keep their boxes.
        for p in 0..4 {
            assert_eq!(out.parts[p].obb, s.parts[p].obb);
        }
    }

    #[test]
    fn mirroring_a_copy_adds_the_new_part_beside_its_group() {
        // Two legs as a reflection group with an explicit copy, and a third leg alone.
        let mut s = stool(&CORNERS[..3]);
        let h = s.hierarchy.as_mut().unwrap();
        // Chain: ((((seat, l1), l2), l3)): make (l1, l2) a group with l2 an explicit copy.
        let plane = Symmetry::Reflect {
            normal: Vec3::x(),
            point: Vec3::zeros(),
        };
        let mut g = Hierarchy::leaf(1);
        g.root = g.push(Node::Sym {
            child: 0,
            symmetry: plane,
            copies: vec![2],
        });
        let mut top = Hierarchy::leaf(0);
        let gid = g.graft_into(g.root, &mut top, &|p| p);
        top.root = top.push(Node::Adj { left: 0, right: gid });
        let l3 = top.push(Node::Leaf { part: 3 });
        top.root = top.push(Node::Adj {
            left: top.root,
            right: l3,
        });
        *h = top;
        s.validate().unwrap();
        let placed = s.placed_boxes();
        // Mirror the copy (front-right leg) across z: the missing back-right corner.
        let source = placed.iter().position(|b| b.part == 2).unwrap();
        let out = apply(
            &s,
            &Edit {
                kind: EditKind::Complete {
                    source,
                    symmetry: Symmetry::Reflect {
                        normal: Vec3::z(),
                        point: Vec3::zeros(),
                    },
                },
                evidence: 0.75,
            },
        )
        .unwrap();
        assert_eq!(out.parts.len(), 5);
        assert!(out.parts[4].obb.corner_distance(&leg(0.25, 0.25)) < 1e-9);
        // The group is untouched, the new leaf sits beside it.
        let h = out.hierarchy.as_ref().unwrap();
        let parents = h.parents();
        let new_leaf = (0..h.nodes.len())
            .find(|&i| matches!(h.nodes[i], Node::Leaf { part: 4 }))
            .unwrap();
        let parent = parents[new_leaf].unwrap();
        assert!(h.nodes[parent]
            .children()
            .any(|c| matches!(h.nodes[c], Node::Sym { .. })));
    }

    #[test]
    fn a_duplicate_is_proposed_for_removal_and_removing_it_keeps_the_rest() {
        let mut s = stool(&CORNERS);
        let mut dup = s.parts[0].clone();
        dup.obb.center += Vec3::new(0.02, 0.0, 0.01);
        s.parts.push(dup);
        let h = s.hierarchy.as_mut().unwrap();
        let l = h.push(Node::Leaf { part: 5 });
        h.root = h.push(Node::Adj {
            left: h.root,
            right: l,
        });
        let removals: Vec<usize> = propose(&s, 0.1)
            .iter()
            .filter_map(|e| match e.kind {
                EditKind::Remove { part } => Some(part),
                _ => None,
            })
            .collect();
        assert_eq!(removals, vec![0, 5]);
        let out = apply(
            &s,
            &Edit {
                kind: EditKind::Remove { part: 5 },
                evidence: 1.0,
            },
        )
        .unwrap();
        assert_eq!(out.parts.len(), 5);
        assert_eq!(out.parts[..], stool(&CORNERS).parts[..]);
    }

    /// Source 0: a stool (seat 0.6 x 0.1 x 0.6 at y 0.55); source 1: one slab `other`.
    fn seat_and_slab(other: Obb) -> Vec<usize> {
        let mut s = stool(&CORNERS);
        s.parts.push(Part::from_obb(other));
        let h = s.hierarchy.as_mut().unwrap();
        let l = h.push(Node::Leaf { part: 5 });
        h.root = h.push(Node::Adj {
            left: h.root,
            right: l,
        });
        let source_of = [0, 0, 0, 0, 0, 1];
        let mut removed: Vec<usize> = propose_stacked(&s, Some(&source_of), &|_, _| false)
            .iter()
            .filter_map(|e| match e.kind {
                EditKind::Remove { part } => Some(part),
                _ => None,
            })
            .collect();
        removed.dedup();
        removed
    }

    #[test]
    fn a_second_seat_is_stacked_but_a_rail_or_a_panel_beside_the_seat_is_not() {
        // Another chair's seat lying on this one: either may go.
        let seat = Obb::axis_aligned(Vec3::new(0.02, 0.64, 0.0), Vec3::new(0.55, 0.08, 0.58));
        assert_eq!(seat_and_slab(seat), vec![0, 5]);
        // A thin plate of the other chair's size sunk in the seat, or lying wholly on it.
        let plate = Obb::axis_aligned(Vec3::new(0.0, 0.57, 0.0), Vec3::new(0.5, 0.01, 0.5));
        assert_eq!(seat_and_slab(plate), vec![0, 5]);
        let plate = Obb::axis_aligned(Vec3::new(0.0, 0.605, 0.0), Vec3::new(0.5, 0.01, 0.5));
        assert_eq!(seat_and_slab(plate), vec![0, 5]);
        // A small plate counts only when sunk in the seat.
        let small = Obb::axis_aligned(Vec3::new(0.0, 0.57, 0.0), Vec3::new(0.3, 0.01, 0.3));
        assert_eq!(seat_and_slab(small), vec![0, 5]);
        let small = Obb::axis_aligned(Vec3::new(0.0, 0.605, 0.0), Vec3::new(0.3, 0.01, 0.3));
        assert!(seat_and_slab(small).is_empty());
        // A rail along the seat, a fifth of its width: a different job.
        let rail = Obb::axis_aligned(Vec3::new(0.0, 0.62, 0.2), Vec3::new(0.6, 0.03, 0.12));
        assert!(seat_and_slab(rail).is_empty());
        // A thin panel on the seat, half over its edge: a panel of the same chair, not a seat.
        let panel = Obb::axis_aligned(Vec3::new(0.25, 0.605, 0.0), Vec3::new(0.5, 0.01, 0.5));
        assert!(seat_and_slab(panel).is_empty());
    }
}
