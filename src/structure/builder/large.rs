//! The builder for shapes with many parts (more than [`LARGE_PARTS`]): the same rules as the
//! exhaustive builder with the searches bounded, so a 2,000-part shape takes a second rather
//! than minutes (the exhaustive search is cubic in the part count or worse).
//!
//! What differs, and why it matters little at this scale:
//! - symmetry partners of a part are looked for among its [`NEAR`] nearest parts of the same
//!   size (rows, rings and mirror pairs are local in real scenes), and a chain's next instance
//!   is looked up in a grid of part centres;
//! - reflection planes are clustered by binned normal and offset instead of part by part;
//! - merging takes pairs in contact from a priority queue fed by a sweep over part bounds;
//!   groups of parts that touch nothing else are then joined by single linkage on their
//!   bounds (a minimum spanning tree), and equal assemblies formed while merging are not
//!   grouped.
//!
//! Still deterministic: ties fall to part indices, and no hash map is iterated for output.

use super::{rings_on_circle, union_volume, verify_chain, Active, Candidate, Ctx, SymmetryGroup};
use crate::geom::contact::box_distance;
use crate::geom::{Symmetry, Vec3};
use crate::structure::{Hierarchy, Node};
use std::cmp::Ordering;
use std::collections::{BTreeSet, BinaryHeap, HashMap};

/// Shapes with more parts than this use the bounded builder.
pub const LARGE_PARTS: usize = 200;
/// Symmetry partners considered per part.
pub const NEAR: usize = 16;

/// For every part, the parts of the same size (within tolerance) nearest to it, nearest first.
fn near_lists(ctx: &Ctx) -> Vec<Vec<usize>> {
    let n = ctx.boxes.len();
    let window = ctx.opts.match_tol * ctx.diag;
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|&a, &b| {
        ctx.sorted_lengths[a][0]
            .total_cmp(&ctx.sorted_lengths[b][0])
            .then(a.cmp(&b))
    });
    let mut lists = vec![Vec::new(); n];
    for (pos, &i) in order.iter().enumerate() {
        let li = ctx.sorted_lengths[i][0];
        let mut cands: Vec<(f64, usize)> = Vec::new();
        let mut consider = |j: usize| {
            if ctx.similar(i, j, ctx.tol(i, j)) {
                cands.push(((ctx.center(j) - ctx.center(i)).norm_squared(), j));
            }
        };
        for &j in order[pos + 1..]
            .iter()
            .take_while(|&&j| ctx.sorted_lengths[j][0] - li <= window)
        {
            consider(j);
        }
        for &j in order[..pos]
            .iter()
            .rev()
            .take_while(|&&j| li - ctx.sorted_lengths[j][0] <= window)
        {
            consider(j);
        }
        let by = |a: &(f64, usize), b: &(f64, usize)| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1));
        if cands.len() > NEAR {
            cands.select_nth_unstable_by(NEAR - 1, by);
            cands.truncate(NEAR);
        }
        cands.sort_by(by);
        lists[i] = cands.into_iter().map(|c| c.1).collect();
    }
    lists
}

/// Unordered candidate pairs `(i, j)`, `i < j`: one is among the other's nearest.
fn near_pairs(near: &[Vec<usize>]) -> BTreeSet<(usize, usize)> {
    let mut pairs = BTreeSet::new();
    for (i, list) in near.iter().enumerate() {
        for &j in list {
            pairs.insert((i.min(j), i.max(j)));
        }
    }
    pairs
}

/// Part centres binned in cubes of the largest matching tolerance.
struct CenterGrid {
    cell: f64,
    cells: HashMap<(i64, i64, i64), Vec<usize>>,
}

impl CenterGrid {
    fn new(ctx: &Ctx) -> Self {
        let cell = (ctx.opts.match_tol * ctx.diag).max(f64::MIN_POSITIVE);
        let mut cells: HashMap<(i64, i64, i64), Vec<usize>> = HashMap::new();
        for i in 0..ctx.boxes.len() {
            cells.entry(Self::key(cell, &ctx.center(i))).or_default().push(i);
        }
        CenterGrid { cell, cells }
    }

    fn key(cell: f64, p: &Vec3) -> (i64, i64, i64) {
        let k = |x: f64| (x / cell).floor() as i64;
        (k(p.x), k(p.y), k(p.z))
    }

    /// Parts whose centre may lie within one cell of `p`, in part order.
    fn around(&self, p: &Vec3) -> Vec<usize> {
        let (x, y, z) = Self::key(self.cell, p);
        let mut out = Vec::new();
        for dx in -1..=1 {
            for dy in -1..=1 {
                for dz in -1..=1 {
                    if let Some(v) = self.cells.get(&(x + dx, y + dy, z + dz)) {
                        out.extend_from_slice(v);
                    }
                }
            }
        }
        out.sort_unstable();
        out
    }
}

/// Symmetry candidates among near parts (see the module docs).
pub(super) fn candidates(ctx: &Ctx) -> Vec<Candidate> {
    let near = near_lists(ctx);
    let pairs = near_pairs(&near);
    let mut out = Vec::new();
    let mut reflected = BTreeSet::new();
    if ctx.opts.reflections {
        let r = reflections(ctx, &pairs);
        reflected = r.1;
        out.extend(r.0);
    }
    if ctx.opts.rotations {
        out.extend(rotations(ctx, &near));
    }
    if ctx.opts.translations {
        out.extend(translations(ctx, &pairs, &reflected));
    }
    out
}

fn reflections(ctx: &Ctx, pairs: &BTreeSet<(usize, usize)>) -> (Vec<Candidate>, BTreeSet<(usize, usize)>) {
    let mut found = Vec::new();
    for &(i, j) in pairs {
        let t = ctx.tol(i, j);
        let d = ctx.center(j) - ctx.center(i);
        let len = d.norm();
        if len <= t {
            continue;
        }
        let normal = super::canonical_sign(d / len);
        let mid = (ctx.center(i) + ctx.center(j)) * 0.5;
        let s = Symmetry::Reflect { normal, point: mid };
        if ctx.matches(&s.apply(&ctx.boxes[i], 1), j, t).is_some() {
            found.push((i, j, s));
        }
    }
    // Support: pairs whose plane falls in the same bin of normal and offset.
    let angle = ctx.opts.plane_angle_tol.max(1e-6);
    let offset = (ctx.opts.match_tol * ctx.diag).max(f64::MIN_POSITIVE);
    let bin = |s: &Symmetry| match s {
        Symmetry::Reflect { normal, point } => {
            let q = |x: f64| (x / angle).round() as i64;
            (
                q(normal.x),
                q(normal.y),
                q(normal.z),
                (normal.dot(point) / offset).round() as i64,
            )
        }
        _ => (0, 0, 0, 0),
    };
    let mut support: HashMap<(i64, i64, i64, i64), usize> = HashMap::new();
    for (_, _, s) in &found {
        *support.entry(bin(s)).or_insert(0) += 2;
    }
    let mapped = found.iter().map(|&(i, j, _)| (i, j)).collect();
    let out = found
        .into_iter()
        .map(|(i, j, s)| {
            let group = SymmetryGroup {
                symmetry: s,
                generator: i,
                copies: vec![j],
            };
            Candidate::new(group, 2, support[&bin(&s)])
        })
        .collect();
    (out, mapped)
}

fn rotations(ctx: &Ctx, near: &[Vec<usize>]) -> Vec<Candidate> {
    let mut seen: BTreeSet<Vec<usize>> = BTreeSet::new();
    let mut out = Vec::new();
    for (i, list) in near.iter().enumerate() {
        let mut pool: Vec<usize> = list.clone();
        pool.push(i);
        pool.sort_unstable();
        for (a, &j) in list.iter().enumerate() {
            if j < i {
                continue;
            }
            for &k in &list[a + 1..] {
                if k < i {
                    continue;
                }
                let t = ctx.tol(i, k).min(ctx.tol(i, j));
                let (pa, pb, pc) = (ctx.center(i), ctx.center(j), ctx.center(k));
                let (u, v) = (pb - pa, pc - pa);
                let w = u.cross(&v);
                let w2 = w.norm_squared();
                if w2 <= 1e-6 * u.norm_squared() * v.norm_squared() {
                    continue;
                }
                let center =
                    pa + (v.cross(&w) * u.norm_squared() + w.cross(&u) * v.norm_squared()) / (2.0 * w2);
                let radius = (pa - center).norm();
                if radius <= t || radius > ctx.diag {
                    continue;
                }
                let axis = w / w2.sqrt();
                let members: Vec<usize> = pool
                    .iter()
                    .copied()
                    .filter(|&m| {
                        let tm = ctx.tol(i, m);
                        if !ctx.similar(i, m, tm) {
                            return false;
                        }
                        let r = ctx.center(m) - center;
                        let h = axis.dot(&r);
                        h.abs() <= tm && ((r - axis * h).norm() - radius).abs() <= tm
                    })
                    .collect();
                if members.len() < 3 || !seen.insert(members.clone()) {
                    continue;
                }
                rings_on_circle(ctx, &members, &center, &axis, radius, t, &mut out);
            }
        }
    }
    out
}

fn translations(
    ctx: &Ctx,
    pairs: &BTreeSet<(usize, usize)>,
    reflected: &BTreeSet<(usize, usize)>,
) -> Vec<Candidate> {
    let grid = CenterGrid::new(ctx);
    let mut done: BTreeSet<(usize, usize)> = BTreeSet::new();
    let mut out = Vec::new();
    for &(i, j) in pairs {
        if done.contains(&(i, j)) {
            continue;
        }
        let t = ctx.tol(i, j);
        let d = ctx.center(j) - ctx.center(i);
        if d.norm() <= t || ctx.matches(&ctx.boxes[i].translated(&d), j, t).is_none() {
            continue;
        }
        let mut chain = vec![i, j];
        for dir in [1.0, -1.0] {
            let mut k = if dir > 0.0 { 2.0 } else { 1.0 };
            while chain.len() <= crate::geom::symmetry::MAX_INSTANCES as usize {
                let image = ctx.boxes[i].translated(&(d * (dir * k)));
                let next = grid
                    .around(&image.center)
                    .into_iter()
                    .filter(|x| !chain.contains(x))
                    .filter_map(|x| {
                        let tx = ctx.tol(i, x);
                        let off = (ctx.center(x) - image.center).norm();
                        if off > tx || !ctx.similar(i, x, tx) {
                            return None;
                        }
                        ctx.matches(&image, x, tx).map(|_| (off, x))
                    })
                    .min_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
                match next {
                    Some((_, x)) if dir > 0.0 => chain.push(x),
                    Some((_, x)) => chain.insert(0, x),
                    None => break,
                }
                k += 1.0;
            }
        }
        for &a in &chain {
            for &b in &chain {
                done.insert((a.min(b), a.max(b)));
            }
        }
        if chain.len() == 2 && (!ctx.opts.translation_pairs || reflected.contains(&(i, j))) {
            continue;
        }
        if chain.len() > crate::geom::symmetry::MAX_INSTANCES as usize {
            continue;
        }
        if chain.last() < chain.first() {
            chain.reverse();
        }
        if let Some(group) = verify_chain(ctx, &chain) {
            let rank = if chain.len() == 2 { 3 } else { 1 };
            out.push(Candidate::new(group, rank, chain.len()));
        }
    }
    out
}

/// A float ordered totally (for the merge queue).
#[derive(Debug, Clone, Copy, PartialEq)]
struct Key(f64);

impl Eq for Key {}

impl PartialOrd for Key {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}

impl Ord for Key {
    fn cmp(&self, other: &Self) -> Ordering {
        self.0.total_cmp(&other.0)
    }
}

/// Pairs of parts within `contact` of each other: a sweep over bounds along x, then the exact
/// box distance.
fn contact_pairs(ctx: &Ctx, contact: f64) -> Vec<(usize, usize)> {
    let n = ctx.boxes.len();
    let bounds: Vec<(Vec3, Vec3)> = ctx.boxes.iter().map(|b| b.aabb()).collect();
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|&a, &b| bounds[a].0.x.total_cmp(&bounds[b].0.x).then(a.cmp(&b)));
    let mut out = Vec::new();
    for (pos, &i) in order.iter().enumerate() {
        let (lo, hi) = bounds[i];
        for &j in &order[pos + 1..] {
            let (lo2, hi2) = bounds[j];
            if lo2.x > hi.x + contact {
                break;
            }
            let apart = (0..3).any(|k| lo2[k] > hi[k] + contact || lo[k] > hi2[k] + contact);
            if !apart && box_distance(&ctx.boxes[i], &ctx.boxes[j]) <= contact {
                out.push((i.min(j), i.max(j)));
            }
        }
    }
    out.sort_unstable();
    out
}

/// Distance between two axis-aligned bounds (0 when they overlap).
fn bounds_distance(a: &Active, b: &Active) -> f64 {
    let gap = (a.lo - b.hi).sup(&(b.lo - a.hi)).sup(&Vec3::zeros());
    gap.norm()
}

/// Merging for large shapes (see the module docs): contact pairs by smallest union bounds,
/// then components by single linkage.
pub(super) fn merge(ctx: &Ctx, groups: &[SymmetryGroup]) -> Hierarchy {
    let boxes = ctx.boxes;
    let n = boxes.len();
    let contact = ctx.opts.contact_tol * ctx.diag;
    let floor = 1e-9 * ctx.diag;
    let mut h = Hierarchy {
        root: 0,
        nodes: Vec::with_capacity(2 * n),
    };
    let mut slots: Vec<Option<Active>> = Vec::new();
    let mut slot_of_part = vec![usize::MAX; n];
    let mut grouped = vec![false; n];
    let mut initial: Vec<Active> = Vec::new();
    for g in groups {
        let leaf = h.push(Node::Leaf { part: g.generator });
        let id = h.push(Node::Sym {
            child: leaf,
            symmetry: g.symmetry,
            copies: g.copies.clone(),
        });
        for p in g.parts() {
            grouped[p] = true;
        }
        initial.push(Active::new(boxes, id, g.parts()));
    }
    for p in (0..n).filter(|&p| !grouped[p]) {
        let id = h.push(Node::Leaf { part: p });
        initial.push(Active::new(boxes, id, vec![p]));
    }
    initial.sort_by_key(|a| a.first_part);
    for a in initial {
        for &p in &a.parts {
            slot_of_part[p] = slots.len();
        }
        slots.push(Some(a));
    }
    // Contact neighbours of every slot.
    let mut neighbours: Vec<BTreeSet<usize>> = vec![BTreeSet::new(); slots.len()];
    for (i, j) in contact_pairs(ctx, contact) {
        let (a, b) = (slot_of_part[i], slot_of_part[j]);
        if a != b {
            neighbours[a].insert(b);
            neighbours[b].insert(a);
        }
    }
    type Entry = std::cmp::Reverse<(Key, (usize, usize), usize, usize)>;
    let entry = |slots: &[Option<Active>], a: usize, b: usize| -> Entry {
        let (x, y) = (
            slots[a].as_ref().expect("alive"),
            slots[b].as_ref().expect("alive"),
        );
        let key = (x.first_part.min(y.first_part), x.first_part.max(y.first_part));
        std::cmp::Reverse((Key(union_volume(x, y, floor)), key, a, b))
    };
    let mut heap: BinaryHeap<Entry> = BinaryHeap::new();
    for (a, list) in neighbours.iter().enumerate() {
        for &b in list.iter().filter(|&&b| b > a) {
            heap.push(entry(&slots, a, b));
        }
    }
    let join = |h: &mut Hierarchy, slots: &mut Vec<Option<Active>>, a: usize, b: usize| -> usize {
        let x = slots[a].take().expect("alive");
        let y = slots[b].take().expect("alive");
        let (left, right) = if x.first_part < y.first_part {
            (x, y)
        } else {
            (y, x)
        };
        let id = h.push(Node::Adj {
            left: left.id,
            right: right.id,
        });
        let mut parts = left.parts;
        parts.extend_from_slice(&right.parts);
        slots.push(Some(Active {
            id,
            first_part: left.first_part.min(right.first_part),
            lo: left.lo.inf(&right.lo),
            hi: left.hi.sup(&right.hi),
            parts,
        }));
        slots.len() - 1
    };
    while let Some(std::cmp::Reverse((_, _, a, b))) = heap.pop() {
        if slots[a].is_none() || slots[b].is_none() {
            continue;
        }
        let c = join(&mut h, &mut slots, a, b);
        let mut merged: BTreeSet<usize> = std::mem::take(&mut neighbours[a]);
        merged.extend(std::mem::take(&mut neighbours[b]));
        merged.remove(&a);
        merged.remove(&b);
        for &x in &merged {
            neighbours[x].remove(&a);
            neighbours[x].remove(&b);
            neighbours[x].insert(c);
        }
        neighbours.push(BTreeSet::new());
        for &x in &merged {
            heap.push(entry(&slots, c, x));
        }
        neighbours[c] = merged;
    }
    // Components that touch nothing else: single linkage on their bounds (Prim's tree, then
    // its edges shortest first).
    let alive: Vec<usize> = (0..slots.len()).filter(|&s| slots[s].is_some()).collect();
    if alive.len() > 1 {
        let k = alive.len();
        let node = |s: usize| slots[alive[s]].as_ref().expect("alive");
        let mut in_tree = vec![false; k];
        let mut best = vec![(f64::INFINITY, 0usize); k];
        let mut edges: Vec<(Key, (usize, usize), usize, usize)> = Vec::with_capacity(k - 1);
        in_tree[0] = true;
        let mut last = 0;
        for _ in 1..k {
            for s in 0..k {
                if !in_tree[s] {
                    let d = bounds_distance(node(last), node(s));
                    if d < best[s].0 {
                        best[s] = (d, last);
                    }
                }
            }
            let next = (0..k)
                .filter(|&s| !in_tree[s])
                .min_by(|&x, &y| best[x].0.total_cmp(&best[y].0).then(x.cmp(&y)))
                .expect("a node outside the tree");
            in_tree[next] = true;
            let from = best[next].1;
            let (fa, fb) = (node(from).first_part, node(next).first_part);
            edges.push((Key(best[next].0), (fa.min(fb), fa.max(fb)), from, next));
            last = next;
        }
        edges.sort();
        // Union-find over the components, each root holding its current slot.
        let mut parent: Vec<usize> = (0..k).collect();
        let mut slot_of: Vec<usize> = alive.clone();
        fn find(parent: &mut [usize], mut x: usize) -> usize {
            while parent[x] != x {
                parent[x] = parent[parent[x]];
                x = parent[x];
            }
            x
        }
        for (_, _, a, b) in edges {
            let (ra, rb) = (find(&mut parent, a), find(&mut parent, b));
            let c = join(&mut h, &mut slots, slot_of[ra], slot_of[rb]);
            parent[rb] = ra;
            slot_of[ra] = c;
        }
    }
    let root = slots
        .iter()
        .rev()
        .find_map(|s| s.as_ref().map(|a| a.id))
        .expect("one node remains");
    h.root = root;
    h.compacted()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geom::Obb;
    use crate::structure::builder::{try_build_hierarchy, BuildOptions};

    fn grid(n: usize, gap: f64) -> Vec<Obb> {
        let side = (n as f64).sqrt().ceil() as usize;
        (0..n)
            .map(|k| {
                let (x, z) = ((k % side) as f64, (k / side) as f64);
                let s = 0.5 + 0.4 * (((k * 7919) % 97) as f64 / 97.0);
                Obb::axis_aligned(
                    Vec3::new(x * (1.0 + gap), s / 2.0, z * (1.0 + gap)),
                    Vec3::new(s, s, s),
                )
            })
            .collect()
    }

    #[test]
    fn large_shapes_get_a_valid_tree_over_every_part() {
        for (n, gap) in [(LARGE_PARTS + 1, 0.0), (600, 0.3), (900, 0.0)] {
            let boxes = grid(n, gap);
            let h = try_build_hierarchy(&boxes, &BuildOptions::default()).unwrap();
            h.validate(n).unwrap();
            assert_eq!(h.all_parts(h.root).len(), n);
            // Deterministic.
            assert_eq!(h, try_build_hierarchy(&boxes, &BuildOptions::default()).unwrap());
        }
    }

    #[test]
    fn rows_of_equal_boxes_become_translation_groups() {
        // Ten rows of 25 equal slats each, one row per size.
        let mut boxes = Vec::new();
        for r in 0..10 {
            let w = 0.2 + 0.05 * r as f64;
            for k in 0..25 {
                boxes.push(Obb::axis_aligned(
                    Vec3::new(k as f64 * 0.5, r as f64 * 2.0, 0.0),
                    Vec3::new(w, 1.0, 0.1),
                ));
            }
        }
        let h = try_build_hierarchy(&boxes, &BuildOptions::default()).unwrap();
        h.validate(boxes.len()).unwrap();
        let rows = h
            .nodes
            .iter()
            .filter(|n| matches!(n, Node::Sym { symmetry: Symmetry::Translate { count, .. }, .. } if *count >= 20))
            .count();
        assert!(rows >= 8, "{rows} long rows found");
    }

    #[test]
    fn parts_in_contact_merge_before_distant_ones() {
        // Two clusters far apart: each cluster's parts are joined below the root.
        let mut boxes = grid(150, 0.0);
        boxes.extend(
            grid(150, 0.0)
                .into_iter()
                .map(|b| b.translated(&Vec3::new(100.0, 0.0, 0.0))),
        );
        let h = try_build_hierarchy(&boxes, &BuildOptions::default()).unwrap();
        let Node::Adj { left, right } = h.nodes[h.root] else {
            panic!("the root joins the two clusters")
        };
        let mut l = h.all_parts(left);
        let mut r = h.all_parts(right);
        l.sort_unstable();
        r.sort_unstable();
        assert_eq!(l, (0..150).collect::<Vec<_>>());
        assert_eq!(r, (150..300).collect::<Vec<_>>());
    }

    #[test]
    fn near_lists_hold_only_similar_parts_nearest_first() {
        let boxes = grid(300, 0.1);
        let opts = BuildOptions::default();
        let ctx = Ctx::new(&boxes, &opts);
        let near = near_lists(&ctx);
        for (i, list) in near.iter().enumerate() {
            assert!(list.len() <= NEAR);
            assert!(!list.contains(&i));
            let d: Vec<f64> = list
                .iter()
                .map(|&j| (ctx.center(j) - ctx.center(i)).norm())
                .collect();
            assert!(d.windows(2).all(|w| w[0] <= w[1]));
            assert!(list.iter().all(|&j| ctx.similar(i, j, ctx.tol(i, j))));
        }
    }
}
