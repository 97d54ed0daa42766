//! Synthetic corruption of training trees, mimicking creative assembly: Gaussian noise on the
//! box parameters, a displaced sub-group of parts, perturbed symmetry groups (denoising), and
//! a missing or duplicated part (synthesis).

use rand::Rng;
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};

use super::data::Tree;
use crate::geom::{Obb, Symmetry, Vec3};
use crate::model::box_from_params;
use crate::structure::{Hierarchy, Node, NodeId};

/// Noise levels as fractions of the tree's scale (the diagonal of its boxes' bounds).
/// The defaults correspond to the SCORES demo's noise on GRASS chairs (whose diagonal is
/// about 2): 0.08 on centers and first axis, 0.03 on lengths and second axis.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct NoiseConfig {
    /// Deviation of each box center coordinate, relative to the scale.
    pub center: f64,
    /// Deviation of each box edge length, relative to the scale.
    pub length: f64,
    /// Deviation of each coordinate of a box's first axis (a unit vector: not scaled).
    pub axis1: f64,
    /// Deviation of each coordinate of a box's second axis (not scaled).
    pub axis2: f64,
    /// Deviation of the displacement of one random sub-group of parts.
    pub group: f64,
    /// Deviation added to symmetry directions and points.
    pub symmetry: f64,
    /// Each sample's level is `uniform(min_scale, 1)` times the above.
    pub min_scale: f64,
    /// Stage 2: fraction of noisy samples made like a composition's input instead: the whole
    /// shape's parts split into two groups whose induced hierarchies are joined under a new
    /// root, the second group moved away, every box noised (see [`merged`]).
    pub merge: f64,
    /// Largest distance the second group moves, relative to the scale (uniform up to it).
    pub merge_distance: f64,
    /// Largest box noise level of merged samples (uniform up to it), in the units of
    /// [`crate::geom::noise::perturb_box`].
    pub merge_noise: f64,
    /// Corrector stage: largest relative scale change of a group in a cross-shape sample
    /// ([`crossed`]).
    pub cross_scale: f64,
    /// ... largest distance it moves, relative to the scale.
    pub cross_distance: f64,
    /// ... largest box noise level on top.
    pub cross_noise: f64,
    /// Stage 2: fraction of noisy samples that are the shape itself with a group of parts
    /// detached or pushed in ([`detached`]): negatives that teach the prior contact.
    pub detach: f64,
}

impl Default for NoiseConfig {
    fn default() -> Self {
        NoiseConfig {
            center: 0.04,
            length: 0.015,
            axis1: 0.08,
            axis2: 0.03,
            group: 0.06,
            symmetry: 0.025,
            min_scale: 0.3,
            merge: 0.0,
            merge_distance: 0.4,
            merge_noise: 0.1,
            cross_scale: 0.3,
            cross_distance: 0.2,
            cross_noise: 0.02,
            detach: 0.0,
        }
    }
}

/// The scale noise is relative to: the diagonal of the boxes' bounds (at least 1e-6).
pub fn scale_of(boxes: &[Obb]) -> f64 {
    crate::geom::obb::bounds_of(boxes)
        .map(|(lo, hi)| (hi - lo).norm())
        .unwrap_or(1.0)
        .max(1e-6)
}

fn gauss(rng: &mut impl Rng, sd: f64) -> f64 {
    if sd <= 0.0 {
        return 0.0;
    }
    Normal::new(0.0, sd).expect("positive deviation").sample(rng)
}

fn gvec(rng: &mut impl Rng, sd: f64) -> Vec3 {
    Vec3::new(gauss(rng, sd), gauss(rng, sd), gauss(rng, sd))
}

/// A noisy copy of a tree (same hierarchy, same part numbering) at `level` (1 = the
/// configured deviations). `scale` is the length the deviations are relative to.
pub fn noisy(tree: &Tree, cfg: &NoiseConfig, level: f64, scale: f64, rng: &mut impl Rng) -> Tree {
    let s = level * scale;
    let mut boxes: Vec<Obb> = tree
        .boxes
        .iter()
        .map(|b| {
            let mut p = b.to_params();
            let sd = [cfg.center, cfg.length, cfg.axis1, cfg.axis2];
            for (k, v) in p.iter_mut().enumerate() {
                // Axes are unit vectors: their noise is not relative to the shape's scale.
                let d = if k >= 6 { sd[k / 3] * level } else { sd[k / 3] * s };
                *v += gauss(rng, d);
            }
            box_from_params(&p.map(|v| v as f32))
        })
        .collect();
    // Displace one random sub-group (a child subtree of an internal node).
    let h = &tree.hierarchy;
    let internal: Vec<NodeId> = tree.internal_nodes();
    if !internal.is_empty() && cfg.group > 0.0 {
        let n = internal[rng.random_range(0..internal.len())];
        let kids: Vec<NodeId> = h.nodes[n].children().collect();
        let g = kids[rng.random_range(0..kids.len())];
        let d = gvec(rng, cfg.group * s);
        for p in h.all_parts(g) {
            boxes[p].center += d;
        }
    }
    let mut hierarchy = h.clone();
    for node in &mut hierarchy.nodes {
        if let Node::Sym { symmetry, .. } = node {
            *symmetry = perturb_symmetry(symmetry, cfg.symmetry * level, cfg.symmetry * s, rng);
        }
    }
    Tree { boxes, hierarchy }
}

fn perturb_symmetry(sym: &Symmetry, dir_sd: f64, point_sd: f64, rng: &mut impl Rng) -> Symmetry {
    let unit = |v: Vec3, rng: &mut _| {
        let w = v + gvec(rng, dir_sd);
        if w.norm() < 1e-6 {
            v
        } else {
            w.normalize()
        }
    };
    match *sym {
        Symmetry::Reflect { normal, point } => Symmetry::Reflect {
            normal: unit(normal, rng),
            point: point + gvec(rng, point_sd),
        },
        Symmetry::Rotate { axis, point, count } => Symmetry::Rotate {
            axis: unit(axis, rng),
            point: point + gvec(rng, point_sd),
            count,
        },
        Symmetry::Translate { displacement, count } => {
            let d = displacement + gvec(rng, point_sd * 0.5);
            Symmetry::Translate {
                displacement: if d.norm() < 1e-6 { displacement } else { d },
                count,
            }
        }
    }
}

/// A composition-like corruption of a whole tree: its parts split at random into two
/// non-empty groups (in part order), each group's induced hierarchy, joined under a new
/// adjacency root. Returns the clean tree with that hierarchy (the target) and its corrupted
/// copy: group b moved by up to `merge_distance * scale` in a random direction (its symmetry
/// groups with it), every box perturbed at a level up to `merge_noise`. `None` for a tree with
/// fewer than two parts.
pub fn merged(tree: &Tree, cfg: &NoiseConfig, scale: f64, rng: &mut impl Rng) -> Option<(Tree, Tree)> {
    use crate::geom::noise::{perturb_box, random_direction};
    use crate::structure::induced_hierarchy;
    let n = tree.boxes.len();
    if n < 2 {
        return None;
    }
    let size = rng.random_range(1..n);
    let mut idx: Vec<usize> = (0..n).collect();
    for i in (1..n).rev() {
        idx.swap(i, rng.random_range(0..=i));
    }
    let mut a: Vec<usize> = idx[..size].to_vec();
    let mut b: Vec<usize> = idx[size..].to_vec();
    a.sort_unstable();
    b.sort_unstable();
    let ha = induced_hierarchy(&tree.hierarchy, &a)?;
    let hb = induced_hierarchy(&tree.hierarchy, &b)?;
    let hierarchy = Hierarchy::join(&ha, &hb, a.len()).compacted();
    let boxes: Vec<Obb> = a.iter().chain(&b).map(|&p| tree.boxes[p]).collect();
    let clean = Tree {
        boxes: boxes.clone(),
        hierarchy,
    };
    let level = rng.random_range(0.0..=cfg.merge_noise.max(0.0));
    let shift = random_direction(rng) * (rng.random_range(0.0..=cfg.merge_distance.max(0.0)) * scale);
    let mut noisy = clean.clone();
    for (i, bx) in noisy.boxes.iter_mut().enumerate() {
        *bx = perturb_box(bx, level, scale, rng);
        if i >= a.len() {
            bx.center += shift;
        }
    }
    let na = a.len();
    noisy.hierarchy.translate_groups(&|p| p >= na, &shift);
    Some((clean, noisy))
}

/// The height a tree is cut at into upper and lower parts: the centre of its seat (the
/// widest box that is thinnest vertically), else the median box centre. y is up.
pub fn cut_height(boxes: &[Obb]) -> Option<f64> {
    let seat = boxes
        .iter()
        .filter_map(|b| {
            let (lo, hi) = b.aabb();
            let e: Vec3 = hi - lo;
            (e.y <= e.x && e.y <= e.z).then_some((e.x * e.z, b.center.y))
        })
        .max_by(|a, b| a.0.total_cmp(&b.0));
    match seat {
        Some((_, y)) => Some(y),
        None => {
            let mut ys: Vec<f64> = boxes.iter().map(|b| b.center.y).collect();
            ys.sort_by(f64::total_cmp);
            ys.get(ys.len() / 2).copied()
        }
    }
}

/// Box `b` under `x -> c + D (x - c) + t` with `D` diagonal (the centre exactly, each side
/// scaled by the stretch of its axis).
fn stretched(b: &Obb, d: &Vec3, c: &Vec3, t: &Vec3) -> Obb {
    Obb {
        center: c + d.component_mul(&(b.center - c)) + t,
        lengths: Vec3::from_fn(|k, _| b.lengths[k] * d.component_mul(&b.axes[k]).norm()),
        axes: b.axes,
    }
}

/// A cross-shape corruption, like the input of a composition of two different shapes: the
/// upper parts of `t` (cut at its seat) with the lower parts of `u` fitted into the bounds
/// of `t`'s own lower parts (the target: a hybrid whose parts meet where `t`'s did), and the
/// same hybrid with one of its two groups re-scaled (horizontally and vertically by up to
/// `1 + cross_scale`) and re-placed (up to `cross_distance` of the scale, leaving a gap, an
/// overlap or a sideways offset), every box noised a little (the input). Hierarchies are the
/// groups' induced subtrees joined under a new root. `None` when either tree has no upper or
/// no lower parts.
pub fn crossed(t: &Tree, u: &Tree, cfg: &NoiseConfig, rng: &mut impl Rng) -> Option<(Tree, Tree)> {
    use crate::geom::noise::perturb_box;
    use crate::structure::induced_hierarchy;
    let split = |tr: &Tree| -> Option<(Vec<usize>, Vec<usize>)> {
        let h = cut_height(&tr.boxes)?;
        let (up, low): (Vec<usize>, Vec<usize>) =
            (0..tr.boxes.len()).partition(|&i| tr.boxes[i].center.y >= h);
        (!up.is_empty() && !low.is_empty()).then_some((up, low))
    };
    let (t_up, t_low) = split(t)?;
    let (_, u_low) = split(u)?;
    let bounds = |tr: &Tree, parts: &[usize]| {
        let b: Vec<Obb> = parts.iter().map(|&p| tr.boxes[p]).collect();
        crate::geom::obb::bounds_of(&b).expect("parts")
    };
    let (tlo, thi) = bounds(t, &t_low);
    let (ulo, uhi) = bounds(u, &u_low);
    let (te, ue) = (thi - tlo, uhi - ulo);
    // Horizontal scale shared by x and z (rotation groups about y stay groups).
    let horizontal = ((te.x * te.z) / (ue.x * ue.z).max(1e-12)).sqrt().clamp(0.5, 2.0);
    let vertical = (te.y / ue.y.max(1e-12)).clamp(0.5, 2.0);
    let fit = Vec3::new(horizontal, vertical, horizontal);
    let (uc, tc) = ((ulo + uhi) * 0.5, (tlo + thi) * 0.5);
    let ha = induced_hierarchy(&t.hierarchy, &t_up)?;
    let mut hb = induced_hierarchy(&u.hierarchy, &u_low)?;
    let linear = nalgebra::Matrix3::from_diagonal(&fit);
    hb.transform_groups(&|_| true, &linear, &(tc - linear * uc));
    let na = t_up.len();
    let hierarchy = Hierarchy::join(&ha, &hb, na).compacted();
    let mut boxes: Vec<Obb> = t_up.iter().map(|&p| t.boxes[p]).collect();
    boxes.extend(
        u_low
            .iter()
            .map(|&p| stretched(&u.boxes[p], &fit, &uc, &(tc - uc))),
    );
    let clean = Tree { boxes, hierarchy };
    let scale = scale_of(&clean.boxes);
    // Corrupt one group as a whole.
    let moved_lower = rng.random_bool(0.5);
    let in_group = |i: usize| (i >= na) == moved_lower;
    let group: Vec<Obb> = (0..clean.boxes.len())
        .filter(|&i| in_group(i))
        .map(|i| clean.boxes[i])
        .collect();
    let (glo, ghi) = crate::geom::obb::bounds_of(&group)?;
    let gc = (glo + ghi) * 0.5;
    let s = cfg.cross_scale.max(0.0);
    let h = 1.0 + rng.random_range(-s..=s);
    let v = 1.0 + rng.random_range(-s..=s) * 0.5;
    let d = Vec3::new(h, v, h);
    let shift = Vec3::new(
        rng.random_range(-1.0..=1.0) * 0.5,
        rng.random_range(-1.0..=1.0),
        rng.random_range(-1.0..=1.0) * 0.5,
    ) * (rng.random_range(0.0..=cfg.cross_distance.max(0.0)) * scale);
    let level = rng.random_range(0.0..=cfg.cross_noise.max(0.0));
    let mut noisy = clean.clone();
    for (i, bx) in noisy.boxes.iter_mut().enumerate() {
        if in_group(i) {
            *bx = stretched(bx, &d, &gc, &shift);
        }
        *bx = perturb_box(bx, level, scale, rng);
    }
    let linear = nalgebra::Matrix3::from_diagonal(&d);
    noisy
        .hierarchy
        .transform_groups(&in_group, &linear, &(gc - linear * gc + shift));
    Some((clean, noisy))
}

/// The tree with one group of parts, cut at the seat ([`cut_height`]), moved off the rest as
/// a merge of two shapes can leave it: the lower parts lowered by 3 to 15% of the scale (legs
/// hanging under the seat), or raised by 2 to 8% (legs through the seat), or the upper parts
/// slid along x or z by 5 to 15% (a seat beside its legs). Same hierarchy and part numbering;
/// symmetry groups inside the moved group move with it. `None` when the cut leaves either
/// group empty.
pub fn detached(t: &Tree, rng: &mut impl Rng) -> Option<Tree> {
    let h = cut_height(&t.boxes)?;
    let upper: Vec<bool> = t.boxes.iter().map(|b| b.center.y >= h).collect();
    if upper.iter().all(|&u| u) || upper.iter().all(|&u| !u) {
        return None;
    }
    let scale = scale_of(&t.boxes);
    let (moved_upper, shift) = match rng.random_range(0..3) {
        0 => (false, Vec3::new(0.0, -rng.random_range(0.03..=0.15) * scale, 0.0)),
        1 => (false, Vec3::new(0.0, rng.random_range(0.02..=0.08) * scale, 0.0)),
        _ => {
            let d = rng.random_range(0.05..=0.15) * scale * if rng.random_bool(0.5) { 1.0 } else { -1.0 };
            (
                true,
                if rng.random_bool(0.5) {
                    Vec3::new(d, 0.0, 0.0)
                } else {
                    Vec3::new(0.0, 0.0, d)
                },
            )
        }
    };
    let mut out = t.clone();
    let moved = |p: usize| upper.get(p).is_some_and(|&u| u == moved_upper);
    for (p, b) in out.boxes.iter_mut().enumerate() {
        if moved(p) {
            b.center += shift;
        }
    }
    out.hierarchy.translate_groups(&moved, &shift);
    Some(out)
}

/// Parent of every node.
fn parents(h: &Hierarchy) -> Vec<Option<NodeId>> {
    h.parents()
}

/// Is `id` in the subtree of `top`?
fn under(parents: &[Option<NodeId>], mut id: NodeId, top: NodeId) -> bool {
    loop {
        if id == top {
            return true;
        }
        match parents[id] {
            Some(p) => id = p,
            None => return false,
        }
    }
}

/// Rebuilds a tree after editing its arena: drops unreachable nodes and unused boxes,
/// renumbering both; returns the new id of `keep`.
fn rebuild(h: &Hierarchy, boxes: &[Obb], keep: NodeId) -> (Tree, NodeId) {
    let order = h.post_order();
    let new_keep = order
        .iter()
        .position(|&x| x == keep)
        .expect("kept node is reachable");
    let c = h.compacted();
    let mut map = vec![usize::MAX; boxes.len()];
    let mut nb = Vec::new();
    for p in c.all_parts(c.root) {
        map[p] = nb.len();
        nb.push(boxes[p]);
    }
    let mut c2 = c;
    c2.remap_parts(|p| map[p]);
    (
        Tree {
            boxes: nb,
            hierarchy: c2,
        },
        new_keep,
    )
}

/// Removes one part (a leaf, or the symmetry group over it) from the substructure under
/// `top`; its adjacency parent is replaced by the sibling. Parts inside the generator of a
/// group with explicit copies are never removed (the copies would no longer match). Returns
/// the corrupted tree and the new id of the substructure's root, or `None` when nothing under
/// `top` can be removed.
pub fn remove_part(tree: &Tree, top: NodeId, rng: &mut impl Rng) -> Option<(Tree, NodeId)> {
    let h = &tree.hierarchy;
    let par = parents(h);
    // Removable units: a leaf climbed through symmetry parents, whose parent is an adjacency
    // node inside the substructure.
    let mut units = Vec::new();
    for id in h.post_order() {
        if !matches!(h.nodes[id], Node::Leaf { .. }) || !under(&par, id, top) {
            continue;
        }
        let mut u = id;
        while let Some(p) = par[u] {
            if matches!(h.nodes[p], Node::Sym { .. }) && p != top {
                u = p;
            } else {
                break;
            }
        }
        if u == top {
            continue;
        }
        if let Some(p) = par[u] {
            if matches!(h.nodes[p], Node::Adj { .. })
                && under(&par, p, top)
                && !h.under_explicit_copies(&par, p)
            {
                units.push((u, p));
            }
        }
    }
    if units.is_empty() {
        return None;
    }
    let (u, p) = units[rng.random_range(0..units.len())];
    let Node::Adj { left, right } = h.nodes[p] else {
        unreachable!()
    };
    let sibling = if left == u { right } else { left };
    let mut e = h.clone();
    // Point whoever referenced p at the sibling.
    match par[p] {
        None => e.root = sibling,
        Some(g) => match &mut e.nodes[g] {
            Node::Adj { left, right } => {
                if *left == p {
                    *left = sibling
                } else {
                    *right = sibling
                }
            }
            Node::Sym { child, .. } => *child = sibling,
            Node::Leaf { .. } => unreachable!(),
        },
    }
    let keep = if p == top { sibling } else { top };
    Some(rebuild(&e, &tree.boxes, keep))
}

/// Duplicates one leaf box of the substructure under `top` (slightly moved and jittered,
/// overlapping the original), grouped with it by a new adjacency node.
pub fn duplicate_part(tree: &Tree, top: NodeId, rng: &mut impl Rng) -> Option<(Tree, NodeId)> {
    let h = &tree.hierarchy;
    let par = parents(h);
    let leaves: Vec<NodeId> = h
        .post_order()
        .into_iter()
        .filter(|&id| {
            matches!(h.nodes[id], Node::Leaf { .. })
                && under(&par, id, top)
                && !h.under_explicit_copies(&par, id)
        })
        .collect();
    if leaves.is_empty() {
        return None;
    }
    let l = leaves[rng.random_range(0..leaves.len())];
    let Node::Leaf { part } = h.nodes[l] else {
        unreachable!()
    };
    let src = tree.boxes[part];
    let shift = Vec3::new(
        gauss(rng, 0.3 * src.lengths.x),
        gauss(rng, 0.3 * src.lengths.y),
        gauss(rng, 0.3 * src.lengths.z),
    );
    let world = src.rotation() * shift;
    let mut p = src.to_params();
    for k in 0..3 {
        p[k] += world[k];
    }
    for v in p.iter_mut().skip(3).take(3) {
        *v *= 1.0 + gauss(rng, 0.1);
    }
    let dup = box_from_params(&p.map(|v| v as f32));
    let mut boxes = tree.boxes.clone();
    boxes.push(dup);
    let mut e = h.clone();
    let nl = e.push(Node::Leaf {
        part: boxes.len() - 1,
    });
    let (a, b) = if rng.random_bool(0.5) { (l, nl) } else { (nl, l) };
    let adj = e.push(Node::Adj { left: a, right: b });
    match par[l] {
        None => e.root = adj,
        Some(g) => match &mut e.nodes[g] {
            Node::Adj { left, right } => {
                if *left == l {
                    *left = adj
                } else {
                    *right = adj
                }
            }
            Node::Sym { child, .. } => *child = adj,
            Node::Leaf { .. } => unreachable!(),
        },
    }
    Some(rebuild(&e, &boxes, top))
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn merged_samples_split_join_and_move_one_group() {
        let b = |x: f64| Obb::axis_aligned(Vec3::new(x, 0.0, 0.0), Vec3::repeat(0.2));
        let boxes = vec![b(0.0), b(1.0), b(2.0), b(3.0)];
        let mut h = Hierarchy::leaf(0);
        for p in 1..4 {
            let l = h.push(Node::Leaf { part: p });
            h.root = h.push(Node::Adj {
                left: h.root,
                right: l,
            });
        }
        let tree = Tree { boxes, hierarchy: h };
        let cfg = NoiseConfig {
            merge_noise: 0.0,
            merge_distance: 0.5,
            ..NoiseConfig::default()
        };
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let mut moved_any = false;
        for _ in 0..20 {
            let (clean, noisy) = merged(&tree, &cfg, 1.0, &mut rng).unwrap();
            clean.hierarchy.validate(4).unwrap();
            assert_eq!(clean.hierarchy, noisy.hierarchy);
            // The root joins the two groups; the clean boxes are the originals reordered.
            let Node::Adj { left, .. } = clean.hierarchy.nodes[clean.hierarchy.root] else {
                panic!("root is not an adjacency node")
            };
            let na = clean.hierarchy.all_parts(left).len();
            assert!((1..4).contains(&na));
            let mut xs: Vec<f64> = clean.boxes.iter().map(|b| b.center.x).collect();
            xs.sort_by(f64::total_cmp);
            assert_eq!(xs, vec![0.0, 1.0, 2.0, 3.0]);
            // No box noise: group a stays, group b moves rigidly by at most 0.5.
            let d: Vec<Vec3> = (0..4)
                .map(|i| noisy.boxes[i].center - clean.boxes[i].center)
                .collect();
            for (i, di) in d.iter().enumerate() {
                if i < na {
                    assert_eq!(di.norm(), 0.0);
                } else {
                    assert!((di - d[3]).norm() < 1e-12 && di.norm() <= 0.5 + 1e-12);
                    moved_any |= di.norm() > 1e-3;
                }
            }
        }
        assert!(moved_any);
        assert!(merged(
            &Tree {
                boxes: vec![b(0.0)],
                hierarchy: Hierarchy::leaf(0)
            },
            &cfg,
            1.0,
            &mut rng
        )
        .is_none());
    }

    #[test]
    fn edits_never_break_explicit_copies_over_a_subtree() {
        // adj(sym(adj(leaf 0, leaf 1), copies [2, 3]), leaf 4): parts 0 and 1 are the generator
        // of a mirrored assembly, so only leaf 4 or the whole group may go or be duplicated.
        let b = |x: f64| Obb::axis_aligned(Vec3::new(x, 0.0, 0.0), Vec3::repeat(0.2));
        let boxes = vec![b(0.5), b(0.8), b(-0.5), b(-0.8), b(0.0)];
        let mut h = Hierarchy::leaf(0);
        let l1 = h.push(Node::Leaf { part: 1 });
        let a = h.push(Node::Adj { left: 0, right: l1 });
        let s = h.push(Node::Sym {
            child: a,
            symmetry: Symmetry::Reflect {
                normal: Vec3::x(),
                point: Vec3::zeros(),
            },
            copies: vec![2, 3],
        });
        let l4 = h.push(Node::Leaf { part: 4 });
        h.root = h.push(Node::Adj { left: s, right: l4 });
        h.validate(5).unwrap();
        let tree = Tree { boxes, hierarchy: h };
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let (mut removed, mut duplicated) = (0, 0);
        for _ in 0..50 {
            if let Some((t, _)) = remove_part(&tree, tree.hierarchy.root, &mut rng) {
                t.hierarchy.validate(t.boxes.len()).unwrap();
                removed += 1;
            }
            let (t, _) = duplicate_part(&tree, tree.hierarchy.root, &mut rng).unwrap();
            t.hierarchy.validate(t.boxes.len()).unwrap();
            // Only leaf 4 can be duplicated: the group keeps its two generator parts.
            assert_eq!(t.boxes.len(), 6);
            duplicated += 1;
        }
        assert!(removed > 0 && duplicated == 50);
    }
}
