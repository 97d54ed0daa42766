//! Hierarchy construction from bare boxes, after GRASS (Li et al. 2017), which SCORES uses
//! when a shape comes without a hierarchy: first group symmetric parts, then merge nodes
//! bottom-up into a binary tree, always taking the pair of adjacent nodes whose union has the
//! smallest bounding box.
//!
//! Everything is deterministic: loops run in part order, ties are broken by part indices and
//! no hash maps are iterated. Tolerances are fractions of the shape's bounding diagonal, so a
//! shape and a moved or uniformly scaled copy of it get the same tree.
//!
//! Symmetry between substructures (GRASS's "two leg pairs" under one node) is detected too
//! (see [`try_build_hierarchy`] and the `nested` module): every part here has its own box, so
//! such groups list the parts realising their instances as explicit copies.

mod large;
mod nested;

pub use large::LARGE_PARTS;

use super::{Hierarchy, Node, NodeId};
use crate::error::{Error, Result};
use crate::geom::contact::{box_distance, shape_diagonal};
use crate::geom::{Obb, Symmetry, Vec3};
use std::cmp::Ordering;
use std::collections::BTreeSet;
use std::f64::consts::TAU;

/// Tolerances and switches of the builder. Lengths are fractions of the shape's bounding
/// diagonal (the diagonal of the axis-aligned bounds of all boxes).
#[derive(Debug, Clone, PartialEq)]
pub struct BuildOptions {
    /// Two boxes are the same box when their sorted edge lengths and their corner sets are
    /// this close (symmetric Hausdorff distance of the 8 corners, which ignores how the axes
    /// are signed or ordered): the tolerance for every symmetry test, for points on a
    /// symmetry plane, ring or line, and for equal sizes. Default 0.02.
    pub match_tol: f64,
    /// ...but never looser than this fraction of the smaller box's own diagonal, so small parts
    /// are compared at their own scale. Default 0.15.
    pub part_match_tol: f64,
    /// Boxes (and nodes) at most this far apart are in contact. Default 0.02.
    pub contact_tol: f64,
    /// Reflection planes whose normals differ by less than this angle (radians) and whose
    /// offsets differ by less than `match_tol` are one plane. Default 0.05 (about 3 degrees).
    pub plane_angle_tol: f64,
    /// Reflective groups: pairs of equal boxes mirrored across a plane.
    pub reflections: bool,
    /// Rotational groups: at least 3 equal boxes equally spaced on a circle, turning with it.
    pub rotations: bool,
    /// Translational groups: at least 3 equal, equally oriented boxes equally spaced on a line.
    pub translations: bool,
    /// Also two-instance translations, for a pair of equal parallel boxes that no reflection
    /// maps onto each other (e.g. tilted slats side by side). A pair that a reflection explains
    /// stays a reflection.
    pub translation_pairs: bool,
    /// Symmetry between whole substructures: groups of groups (two leg pairs related by a
    /// second reflection, rows of equal modules) and equal assemblies formed while merging.
    /// Reflections and translations only; the switches above apply to them too.
    pub nested: bool,
}

impl Default for BuildOptions {
    fn default() -> Self {
        BuildOptions {
            match_tol: 0.02,
            part_match_tol: 0.15,
            contact_tol: 0.02,
            plane_angle_tol: 0.05,
            reflections: true,
            rotations: true,
            translations: true,
            translation_pairs: true,
            nested: true,
        }
    }
}

/// A detected symmetry group over single parts: instance `k` of `symmetry` applied to part
/// `generator` reproduces part `copies[k - 1]`.
#[derive(Debug, Clone, PartialEq)]
pub struct SymmetryGroup {
    /// The group; its instance count is `copies.len() + 1`.
    pub symmetry: Symmetry,
    /// Index of the part the group acts on.
    pub generator: usize,
    /// Indices of the parts realising instances `1..count`, in instance order.
    pub copies: Vec<usize>,
}

impl SymmetryGroup {
    /// All parts of the group, generator first.
    pub fn parts(&self) -> Vec<usize> {
        std::iter::once(self.generator)
            .chain(self.copies.iter().copied())
            .collect()
    }
}

/// Largest distance from a corner of one box to the nearest corner of the other, both ways
/// (Hausdorff distance of the corner sets). Zero exactly when the boxes are the same solid,
/// whatever the sign and order of their axes.
pub fn box_match_distance(a: &Obb, b: &Obb) -> f64 {
    corner_match(&a.corners(), &b.corners(), f64::MAX)
}

/// Hausdorff distance of two corner sets, or infinity as soon as it exceeds `limit`.
fn corner_match(a: &[Vec3; 8], b: &[Vec3; 8], limit: f64) -> f64 {
    let limit2 = limit * limit;
    let mut worst: f64 = 0.0;
    for (p, q) in [(a, b), (b, a)] {
        for x in p {
            let near = q.iter().map(|y| (x - y).norm_squared()).fold(f64::MAX, f64::min);
            if near > limit2 {
                return f64::INFINITY;
            }
            worst = worst.max(near);
        }
    }
    worst.sqrt()
}

/// Per-shape data shared by the detectors.
struct Ctx<'a> {
    boxes: &'a [Obb],
    opts: &'a BuildOptions,
    corners: Vec<[Vec3; 8]>,
    sorted_lengths: Vec<[f64; 3]>,
    diags: Vec<f64>,
    /// Shape diagonal (positive).
    diag: f64,
}

impl<'a> Ctx<'a> {
    fn new(boxes: &'a [Obb], opts: &'a BuildOptions) -> Self {
        let diag = shape_diagonal(boxes).max(f64::MIN_POSITIVE);
        Ctx {
            boxes,
            opts,
            corners: boxes.iter().map(Obb::corners).collect(),
            sorted_lengths: boxes
                .iter()
                .map(|b| {
                    let mut l = [b.lengths.x, b.lengths.y, b.lengths.z];
                    l.sort_by(f64::total_cmp);
                    l
                })
                .collect(),
            diags: boxes.iter().map(Obb::diagonal).collect(),
            diag,
        }
    }

    fn center(&self, i: usize) -> Vec3 {
        self.boxes[i].center
    }

    /// Matching tolerance for parts `i` and `j`.
    fn tol(&self, i: usize, j: usize) -> f64 {
        (self.opts.match_tol * self.diag).min(self.opts.part_match_tol * self.diags[i].min(self.diags[j]))
    }

    /// Same sizes within `tol` (sorted lengths), checked before the corner test. This is part
    /// of the matching criterion, not only a filter: corners within `tol` alone would let
    /// lengths differ by up to `2 tol` (e.g. slats taken for the slightly thicker posts beside
    /// them).
    fn similar(&self, i: usize, j: usize, tol: f64) -> bool {
        let (a, b) = (&self.sorted_lengths[i], &self.sorted_lengths[j]);
        (0..3).all(|k| (a[k] - b[k]).abs() <= tol)
    }

    /// Corner distance of `image` to part `j` if within `tol`.
    fn matches(&self, image: &Obb, j: usize, tol: f64) -> Option<f64> {
        let d = corner_match(&image.corners(), &self.corners[j], tol);
        (d <= tol).then_some(d)
    }
}

/// Flips `v` so its first component of magnitude above 1/2 is positive (every unit vector has
/// one): a canonical sign for directions whose sign carries no meaning.
fn canonical_sign(v: Vec3) -> Vec3 {
    match v.iter().find(|x| x.abs() > 0.5) {
        Some(x) if *x < 0.0 => -v,
        _ => v,
    }
}

/// A candidate group with what ranks it.
struct Candidate {
    group: SymmetryGroup,
    /// 0 rotation, 1 translation (3+), 2 reflection, 3 translation pair.
    rank: u8,
    /// For reflections: parts the same plane explains, mapped onto another part or onto
    /// themselves (so the shape-wide plane wins).
    support: usize,
    parts: Vec<usize>,
}

impl Candidate {
    fn new(group: SymmetryGroup, rank: u8, support: usize) -> Self {
        let mut parts = group.parts();
        parts.sort_unstable();
        Candidate {
            group,
            rank,
            support,
            parts,
        }
    }
}

/// Reflective pairs, clustered by plane. Returns the candidates and the set of pairs `(i, j)`,
/// `i < j`, that some reflection maps onto each other.
fn reflection_candidates(ctx: &Ctx) -> (Vec<Candidate>, BTreeSet<(usize, usize)>) {
    struct Pair {
        i: usize,
        j: usize,
        normal: Vec3,
        mid: Vec3,
    }
    let n = ctx.boxes.len();
    let mut pairs = Vec::new();
    for i in 0..n {
        for j in i + 1..n {
            let t = ctx.tol(i, j);
            if !ctx.similar(i, j, t) {
                continue;
            }
            let d = ctx.center(j) - ctx.center(i);
            let len = d.norm();
            if len <= t {
                continue;
            }
            let normal = canonical_sign(d / len);
            let mid = (ctx.center(i) + ctx.center(j)) * 0.5;
            let s = Symmetry::Reflect { normal, point: mid };
            if ctx.matches(&s.apply(&ctx.boxes[i], 1), j, t).is_some() {
                pairs.push(Pair { i, j, normal, mid });
            }
        }
    }
    let mapped = pairs.iter().map(|p| (p.i, p.j)).collect();

    // Greedy clustering against each cluster's first plane.
    let cos_tol = ctx.opts.plane_angle_tol.cos();
    let offset_tol = ctx.opts.match_tol * ctx.diag;
    let mut clusters: Vec<Vec<usize>> = Vec::new();
    for (k, p) in pairs.iter().enumerate() {
        let home = clusters.iter().position(|c| {
            let seed = &pairs[c[0]];
            seed.normal.dot(&p.normal).abs() >= cos_tol
                && seed.normal.dot(&(p.mid - seed.mid)).abs() <= offset_tol
        });
        match home {
            Some(c) => clusters[c].push(k),
            None => clusters.push(vec![k]),
        }
    }

    let mut out = Vec::new();
    for members in &clusters {
        let seed = pairs[members[0]].normal;
        let normal = members
            .iter()
            .map(|&k| pairs[k].normal * pairs[k].normal.dot(&seed).signum())
            .sum::<Vec3>();
        let normal = canonical_sign(normal.try_normalize(1e-12).unwrap_or(seed));
        let point = members.iter().map(|&k| pairs[k].mid).sum::<Vec3>() / members.len() as f64;
        let mut explained: BTreeSet<usize> = members.iter().flat_map(|&k| [pairs[k].i, pairs[k].j]).collect();
        for p in 0..n {
            let c = ctx.center(p);
            let mirror = Symmetry::Reflect {
                normal,
                point: c - normal * normal.dot(&(c - point)),
            };
            let t = ctx.tol(p, p);
            if normal.dot(&(c - point)).abs() <= t
                && ctx.matches(&mirror.apply(&ctx.boxes[p], 1), p, t).is_some()
            {
                explained.insert(p);
            }
        }
        let support = explained.len();
        for &k in members {
            let p = &pairs[k];
            // The shared plane, through the pair's midpoint projected onto it; the pair's own
            // bisector if the shared plane is too far off for this pair.
            let shared = Symmetry::Reflect {
                normal,
                point: p.mid - normal * normal.dot(&(p.mid - point)),
            };
            let t = ctx.tol(p.i, p.j);
            let symmetry = if ctx.matches(&shared.apply(&ctx.boxes[p.i], 1), p.j, t).is_some() {
                shared
            } else {
                Symmetry::Reflect {
                    normal: p.normal,
                    point: p.mid,
                }
            };
            let group = SymmetryGroup {
                symmetry,
                generator: p.i,
                copies: vec![p.j],
            };
            out.push(Candidate::new(group, 2, support));
        }
    }
    (out, mapped)
}

/// Rotational groups: rings of `n >= 3` equal boxes, equally spaced on a circle (found from
/// triples of centers) and turning with it.
fn rotation_candidates(ctx: &Ctx) -> Vec<Candidate> {
    let n = ctx.boxes.len();
    let mut seen: BTreeSet<Vec<usize>> = BTreeSet::new();
    let mut out = Vec::new();
    let mut on_circle = vec![false; n];
    for i in 0..n {
        for j in i + 1..n {
            if !ctx.similar(i, j, ctx.tol(i, j)) {
                continue;
            }
            on_circle.iter_mut().for_each(|x| *x = false);
            for k in j + 1..n {
                let t = ctx.tol(i, k).min(ctx.tol(i, j));
                if on_circle[k] || !ctx.similar(i, k, t) {
                    continue;
                }
                let (a, b, c) = (ctx.center(i), ctx.center(j), ctx.center(k));
                let (u, v) = (b - a, c - a);
                let w = u.cross(&v);
                let w2 = w.norm_squared();
                // Skip (nearly) collinear centers: no well-defined circle.
                if w2 <= 1e-6 * u.norm_squared() * v.norm_squared() {
                    continue;
                }
                let center =
                    a + (v.cross(&w) * u.norm_squared() + w.cross(&u) * v.norm_squared()) / (2.0 * w2);
                let radius = (a - center).norm();
                if radius <= t || radius > ctx.diag {
                    continue;
                }
                let axis = w / w2.sqrt();
                // Members: boxes like `i` on the same circle.
                let members: Vec<usize> = (0..n)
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
                for &m in &members {
                    if m > j {
                        on_circle[m] = true;
                    }
                }
                if members.len() < 3 || !seen.insert(members.clone()) {
                    continue;
                }
                rings_on_circle(ctx, &members, &center, &axis, radius, t, &mut out);
            }
        }
    }
    out
}

/// Finds equally spaced rings among boxes on one circle and keeps those that verify.
fn rings_on_circle(
    ctx: &Ctx,
    members: &[usize],
    center: &Vec3,
    axis: &Vec3,
    radius: f64,
    tol: f64,
    out: &mut Vec<Candidate>,
) {
    let u = {
        let r = ctx.center(members[0]) - center;
        (r - axis * axis.dot(&r)).normalize()
    };
    let v = axis.cross(&u);
    let angle = |m: usize| {
        let r = ctx.center(m) - center;
        r.dot(&v).atan2(r.dot(&u)).rem_euclid(TAU)
    };
    let angles: Vec<f64> = members.iter().map(|&m| angle(m)).collect();
    let ang_tol = tol / radius;
    let circ = |a: f64, b: f64| {
        let d = (a - b).rem_euclid(TAU);
        d.min(TAU - d)
    };
    let mut rings: BTreeSet<Vec<usize>> = BTreeSet::new();
    for count in (3..=members.len().min(crate::geom::symmetry::MAX_INSTANCES as usize)).rev() {
        let step = TAU / count as f64;
        for s in 0..members.len() {
            // ring[k] = member index at angle angles[s] + k * step.
            let mut ring = vec![s];
            for k in 1..count {
                let target = angles[s] + step * k as f64;
                let best = (0..members.len())
                    .filter(|m| !ring.contains(m))
                    .map(|m| (circ(angles[m], target), m))
                    .filter(|(d, _)| *d <= ang_tol)
                    .min_by(|x, y| x.0.total_cmp(&y.0).then(x.1.cmp(&y.1)));
                match best {
                    Some((_, m)) => ring.push(m),
                    None => break,
                }
            }
            if ring.len() < count {
                continue;
            }
            let parts: Vec<usize> = ring.iter().map(|&m| members[m]).collect();
            let mut key = parts.clone();
            key.sort_unstable();
            if !rings.insert(key) {
                continue;
            }
            if let Some(group) = verify_ring(ctx, &parts) {
                out.push(Candidate::new(group, 0, count));
            }
        }
    }
}

/// `ring` lists parts in angular order. Picks the smallest part as generator, orders the
/// instances so instance 1 is the smaller of its two neighbours, fits axis and center, and
/// checks every instance.
fn verify_ring(ctx: &Ctx, ring: &[usize]) -> Option<SymmetryGroup> {
    let count = ring.len();
    let g = (0..count).min_by_key(|&k| ring[k])?;
    let fwd = ring[(g + 1) % count];
    let back = ring[(g + count - 1) % count];
    let order: Vec<usize> = if fwd <= back {
        (0..count).map(|k| ring[(g + k) % count]).collect()
    } else {
        (0..count).map(|k| ring[(g + count - k) % count]).collect()
    };
    let point = order.iter().map(|&p| ctx.center(p)).sum::<Vec3>() / count as f64;
    let axis = (0..count)
        .map(|k| (ctx.center(order[k]) - point).cross(&(ctx.center(order[(k + 1) % count]) - point)))
        .sum::<Vec3>()
        .try_normalize(1e-300)?;
    let symmetry = Symmetry::Rotate {
        axis,
        point,
        count: count as u32,
    };
    let gen = &ctx.boxes[order[0]];
    for (k, &p) in order.iter().enumerate().skip(1) {
        ctx.matches(&symmetry.apply(gen, k as u32), p, ctx.tol(order[0], p))?;
    }
    Some(SymmetryGroup {
        symmetry,
        generator: order[0],
        copies: order[1..].to_vec(),
    })
}

/// Translational groups: chains of equal, equally oriented boxes at equal steps along a line.
fn translation_candidates(ctx: &Ctx, reflected: &BTreeSet<(usize, usize)>) -> Vec<Candidate> {
    let n = ctx.boxes.len();
    let mut done = vec![false; n * n];
    let mut out = Vec::new();
    for i in 0..n {
        for j in i + 1..n {
            if done[i * n + j] {
                continue;
            }
            let t = ctx.tol(i, j);
            if !ctx.similar(i, j, t) {
                continue;
            }
            let d = ctx.center(j) - ctx.center(i);
            if d.norm() <= t || ctx.matches(&ctx.boxes[i].translated(&d), j, t).is_none() {
                continue;
            }
            let mut chain = vec![i, j];
            // Extend forward (i + k d) and backward (i - k d).
            for dir in [1.0, -1.0] {
                let mut k = if dir > 0.0 { 2.0 } else { 1.0 };
                loop {
                    let image = ctx.boxes[i].translated(&(d * (dir * k)));
                    let next = (0..n)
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
                    done[a * n + b] = true;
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
    }
    out
}

/// Fits the step of a chain by least squares with instance 0 at the generator (which the
/// hierarchy keeps as is) and checks every instance.
fn verify_chain(ctx: &Ctx, chain: &[usize]) -> Option<SymmetryGroup> {
    let c0 = ctx.center(chain[0]);
    let (mut num, mut den) = (Vec3::zeros(), 0.0);
    for (k, &p) in chain.iter().enumerate().skip(1) {
        num += (ctx.center(p) - c0) * k as f64;
        den += (k * k) as f64;
    }
    let symmetry = Symmetry::Translate {
        displacement: num / den,
        count: chain.len() as u32,
    };
    symmetry.validated().ok()?;
    let gen = &ctx.boxes[chain[0]];
    for (k, &p) in chain.iter().enumerate().skip(1) {
        ctx.matches(&symmetry.apply(gen, k as u32), p, ctx.tol(chain[0], p))?;
    }
    Some(SymmetryGroup {
        symmetry,
        generator: chain[0],
        copies: chain[1..].to_vec(),
    })
}

/// Symmetry groups among single parts; every part is in at most one group. Groups that explain
/// more parts win; then rotations over translations over reflections over translation pairs;
/// then reflections whose plane explains more parts; then the smaller part indices. Sorted by
/// generator.
pub fn detect_symmetry_groups(boxes: &[Obb], opts: &BuildOptions) -> Vec<SymmetryGroup> {
    let ctx = Ctx::new(boxes, opts);
    if boxes.len() > LARGE_PARTS {
        return select_groups(large::candidates(&ctx), boxes.len());
    }
    part_groups(&ctx)
}

fn part_groups(ctx: &Ctx) -> Vec<SymmetryGroup> {
    let opts = ctx.opts;
    let mut cands = Vec::new();
    let (refl, reflected) = if opts.reflections {
        reflection_candidates(ctx)
    } else {
        (Vec::new(), BTreeSet::new())
    };
    cands.extend(refl);
    if opts.rotations {
        cands.extend(rotation_candidates(ctx));
    }
    if opts.translations {
        cands.extend(translation_candidates(ctx, &reflected));
    }
    select_groups(cands, ctx.boxes.len())
}

/// The winning candidates (see [`detect_symmetry_groups`]), each part in at most one group.
fn select_groups(mut cands: Vec<Candidate>, n: usize) -> Vec<SymmetryGroup> {
    cands.sort_by(|a, b| {
        b.parts
            .len()
            .cmp(&a.parts.len())
            .then(a.rank.cmp(&b.rank))
            .then(b.support.cmp(&a.support))
            .then(a.parts.cmp(&b.parts))
    });
    let mut used = vec![false; n];
    let mut groups = Vec::new();
    for c in cands {
        if c.parts.iter().any(|&p| used[p]) {
            continue;
        }
        for &p in &c.parts {
            used[p] = true;
        }
        groups.push(c.group);
    }
    groups.sort_by_key(|g| g.generator);
    groups
}

/// Builds a binary hierarchy over `boxes` (part i = box i). Deterministic.
/// Panics if `boxes` is empty; see [`try_build_hierarchy`].
pub fn build_hierarchy(boxes: &[Obb], opts: &BuildOptions) -> Hierarchy {
    try_build_hierarchy(boxes, opts).expect("build_hierarchy needs at least one box")
}

/// [`build_hierarchy`], failing on an empty box list.
///
/// Steps: (a) symmetry groups of single parts ([`detect_symmetry_groups`]); (b) symmetry
/// between the resulting substructures, repeated while new groups appear, so two reflection
/// pairs of legs become a reflection over a reflection ([`BuildOptions::nested`]); (c)
/// bottom-up merging of the pair in contact with the smallest union bounds, and after each
/// merge (b) again for the merged node (e.g. two equal assemblies). Every symmetry node lists
/// its instances as explicit copies, verified part by part within the matching tolerance.
pub fn try_build_hierarchy(boxes: &[Obb], opts: &BuildOptions) -> Result<Hierarchy> {
    if boxes.is_empty() {
        return Err(Error::invalid("hierarchy builder", "there are no boxes"));
    }
    let ctx = Ctx::new(boxes, opts);
    if boxes.len() > LARGE_PARTS {
        let groups = select_groups(large::candidates(&ctx), boxes.len());
        return Ok(large::merge(&ctx, &groups));
    }
    let groups = part_groups(&ctx);
    Ok(merge_nodes(&ctx, &groups))
}

/// A node not yet merged: its arena id, its parts (in [`Hierarchy::all_parts`] order) and their
/// axis-aligned bounds.
struct Active {
    id: NodeId,
    parts: Vec<usize>,
    first_part: usize,
    lo: Vec3,
    hi: Vec3,
}

impl Active {
    fn new(boxes: &[Obb], id: NodeId, parts: Vec<usize>) -> Self {
        let (lo, hi) = crate::geom::obb::bounds_of(parts.iter().map(|&p| &boxes[p]))
            .unwrap_or((Vec3::zeros(), Vec3::zeros()));
        Active {
            id,
            first_part: parts.iter().copied().min().unwrap_or(0),
            parts,
            lo,
            hi,
        }
    }
}

/// The nodes not yet merged, with their pairwise distances (minimum box distance over their
/// parts) and the arena they live in.
struct Forest<'a> {
    ctx: &'a Ctx<'a>,
    h: Hierarchy,
    active: Vec<Active>,
    dist: Vec<Vec<f64>>,
}

impl Forest<'_> {
    /// Replaces the nodes at `members` by `node`, which goes to the smallest of their positions;
    /// its distances are the minima over the members'. Returns its position.
    fn replace(&mut self, members: &[usize], node: Active) -> usize {
        let at = *members.iter().min().expect("members");
        let row: Vec<f64> = (0..self.active.len())
            .map(|x| members.iter().map(|&m| self.dist[m][x]).fold(f64::MAX, f64::min))
            .collect();
        for (x, d) in row.into_iter().enumerate() {
            self.dist[at][x] = d;
            self.dist[x][at] = d;
        }
        self.dist[at][at] = 0.0;
        self.active[at] = node;
        let mut gone: Vec<usize> = members.iter().copied().filter(|&m| m != at).collect();
        gone.sort_unstable();
        for &m in gone.iter().rev() {
            self.active.remove(m);
            self.dist.remove(m);
            for row in &mut self.dist {
                row.remove(m);
            }
        }
        at
    }

    /// Forms a symmetry node for every group among the active nodes (only groups containing
    /// position `with`, if given), repeating while new groups appear. Returns whether any did.
    fn group_substructures(&mut self, mut with: Option<usize>) -> bool {
        let o = self.ctx.opts;
        if !o.nested || !(o.reflections || o.translations || o.translation_pairs) {
            return false;
        }
        let mut any = false;
        loop {
            let groups = {
                let views: Vec<&[usize]> = self.active.iter().map(|a| a.parts.as_slice()).collect();
                nested::node_groups(self.ctx, &views, with)
            };
            if groups.is_empty() {
                return any;
            }
            any = true;
            // Positions shift as groups are applied: track nodes by arena id.
            let ids: Vec<Vec<NodeId>> = groups
                .iter()
                .map(|g| g.members.iter().map(|&m| self.active[m].id).collect())
                .collect();
            let mut last = None;
            for (g, ids) in groups.into_iter().zip(ids) {
                let members: Vec<usize> = ids
                    .iter()
                    .map(|id| self.active.iter().position(|a| a.id == *id).expect("active"))
                    .collect();
                let gen = &self.active[members[0]];
                let id = self.h.push(Node::Sym {
                    child: gen.id,
                    symmetry: g.symmetry,
                    copies: g.copies.clone(),
                });
                let mut parts = gen.parts.clone();
                parts.extend_from_slice(&g.copies);
                let node = Active::new(self.ctx.boxes, id, parts);
                last = Some(self.replace(&members, node));
            }
            if with.is_some() {
                with = last;
            }
        }
    }
}

/// Bottom-up merging (steps b and c of [`try_build_hierarchy`]): nodes are the groups and the
/// remaining single parts; repeatedly merge the pair in contact whose union has the smallest
/// bounding box (AABB volume) or, when no pair is in contact, the closest pair.
fn merge_nodes(ctx: &Ctx, groups: &[SymmetryGroup]) -> Hierarchy {
    let boxes = ctx.boxes;
    let n = boxes.len();
    let diag = ctx.diag;
    let contact = ctx.opts.contact_tol * diag;
    let mut h = Hierarchy {
        root: 0,
        nodes: Vec::with_capacity(2 * n),
    };
    let mut active: Vec<Active> = Vec::new();
    let mut grouped = vec![false; n];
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
        active.push(Active::new(boxes, id, g.parts()));
    }
    for p in (0..n).filter(|&p| !grouped[p]) {
        let id = h.push(Node::Leaf { part: p });
        active.push(Active::new(boxes, id, vec![p]));
    }
    // Canonical order: by smallest part.
    active.sort_by_key(|a| a.first_part);

    // Box distances once; node distances are minima over their parts.
    let mut box_dist = vec![0.0; n * n];
    for i in 0..n {
        for j in i + 1..n {
            let d = box_distance(&boxes[i], &boxes[j]);
            box_dist[i * n + j] = d;
            box_dist[j * n + i] = d;
        }
    }
    let m = active.len();
    let mut dist = vec![vec![0.0; m]; m];
    for a in 0..m {
        for b in a + 1..m {
            let d = active[a]
                .parts
                .iter()
                .flat_map(|&i| active[b].parts.iter().map(move |&j| (i, j)))
                .map(|(i, j)| box_dist[i * n + j])
                .fold(f64::MAX, f64::min);
            dist[a][b] = d;
            dist[b][a] = d;
        }
    }
    let mut f = Forest { ctx, h, active, dist };
    f.group_substructures(None);

    // Costs within this relative margin count as ties (broken by part indices), so rounding
    // noise (e.g. from a global translation) cannot change the tree.
    let floor = 1e-9 * diag;
    let cmp = |x: f64, y: f64| {
        if (x - y).abs() <= 1e-9 * x.abs().max(y.abs()).max(floor) {
            Ordering::Equal
        } else {
            x.total_cmp(&y)
        }
    };
    while f.active.len() > 1 {
        let k = f.active.len();
        let active = &f.active;
        // (apart, distance if apart, volume, a, b): pairs in contact first, then the closer,
        // then the smaller merged bounds, then the smaller parts.
        let mut best: Option<(bool, f64, f64, usize, usize)> = None;
        for a in 0..k {
            for b in a + 1..k {
                let apart = f.dist[a][b] > contact;
                let d = if apart { f.dist[a][b] } else { 0.0 };
                let vol = union_volume(&active[a], &active[b], floor);
                let better = match best {
                    None => true,
                    Some((bap, bd, bv, ba, bb)) => apart
                        .cmp(&bap)
                        .then(cmp(d, bd))
                        .then(cmp(vol, bv))
                        .then(pair_key(active, a, b).cmp(&pair_key(active, ba, bb)))
                        .is_lt(),
                };
                if better {
                    best = Some((apart, d, vol, a, b));
                }
            }
        }
        let Some((_, _, _, a, b)) = best else { break };
        let (left, right) = if active[a].first_part < active[b].first_part {
            (a, b)
        } else {
            (b, a)
        };
        let id = f.h.push(Node::Adj {
            left: active[left].id,
            right: active[right].id,
        });
        // Left parts first: the order `Hierarchy::all_parts` lists them in.
        let mut parts = active[left].parts.clone();
        parts.extend_from_slice(&active[right].parts);
        let merged = Active {
            id,
            first_part: active[a].first_part.min(active[b].first_part),
            lo: active[a].lo.inf(&active[b].lo),
            hi: active[a].hi.sup(&active[b].hi),
            parts,
        };
        let at = f.replace(&[a, b], merged);
        f.group_substructures(Some(at));
    }
    f.h.root = f.active[0].id;
    f.h.compacted()
}

/// Volume of the bounds of two nodes together (each side at least `floor`).
fn union_volume(a: &Active, b: &Active, floor: f64) -> f64 {
    let e = a.hi.sup(&b.hi) - a.lo.inf(&b.lo);
    e.x.max(floor) * e.y.max(floor) * e.z.max(floor)
}

/// Tie-break key of a pair of active nodes: their smallest parts, smaller first.
fn pair_key(active: &[Active], a: usize, b: usize) -> (usize, usize) {
    let (x, y) = (active[a].first_part, active[b].first_part);
    (x.min(y), x.max(y))
}

/// How well a hierarchy's symmetry nodes match expected groups of parts.
#[derive(Debug, Clone, PartialEq)]
pub struct SymmetryRecovery {
    /// Expected groups found exactly (same set of parts under one symmetry node, nested
    /// groups included: all of the node's parts, [`Hierarchy::all_parts`]).
    pub recovered: usize,
    /// Number of expected groups given.
    pub expected: usize,
    /// Groups the hierarchy expresses: symmetry nodes with copies, plus the instances of groups
    /// nested in their generators.
    pub found: usize,
    /// Largest corner distance between instance k of a generator part of a symmetry node and
    /// the copy realising it ([`Hierarchy::sym_instances`]), as a fraction of the shape diagonal.
    pub max_instance_error: f64,
}

impl SymmetryRecovery {
    /// `recovered / expected`, in 0..=1; 1 when no groups were expected.
    pub fn recall(&self) -> f64 {
        if self.expected == 0 {
            1.0
        } else {
            self.recovered as f64 / self.expected as f64
        }
    }

    /// `recovered / found`; 1 when the hierarchy expresses no groups.
    pub fn precision(&self) -> f64 {
        if self.found == 0 {
            1.0
        } else {
            self.recovered as f64 / self.found as f64
        }
    }
}

/// Compares the symmetry nodes of `h` (over the parts `boxes`) with `expected` groups of parts.
///
/// A group of groups also expresses every instance of the groups inside its generator (the two
/// back legs of a reflected leg pair are a pair too), so those images count as found groups:
/// the score does not depend on which instance became the generator.
pub fn evaluate_symmetry_recovery(h: &Hierarchy, boxes: &[Obb], expected: &[Vec<usize>]) -> SymmetryRecovery {
    let diag = shape_diagonal(boxes).max(f64::MIN_POSITIVE);
    let mut max_err: f64 = 0.0;
    // Groups expressed under each node (part lists), bottom-up.
    let mut under: Vec<Vec<Vec<usize>>> = vec![Vec::new(); h.nodes.len()];
    for id in h.post_order() {
        under[id] = match &h.nodes[id] {
            Node::Leaf { .. } => Vec::new(),
            Node::Adj { left, right } => {
                let mut g = std::mem::take(&mut under[*left]);
                g.append(&mut under[*right]);
                g
            }
            Node::Sym { child, symmetry, .. } => {
                let mut g = std::mem::take(&mut under[*child]);
                let instances = h.sym_instances(id);
                if !instances.is_empty() {
                    let image: std::collections::BTreeMap<(u32, usize), usize> =
                        instances.iter().map(|&(k, p, c)| ((k, p), c)).collect();
                    for &(k, p, c) in &instances {
                        max_err =
                            max_err.max(box_match_distance(&symmetry.apply(&boxes[p], k), &boxes[c]) / diag);
                    }
                    let inner = g.clone();
                    for k in 1..symmetry.count() {
                        g.extend(
                            inner
                                .iter()
                                .map(|grp| grp.iter().map(|p| image[&(k, *p)]).collect()),
                        );
                    }
                    g.push(h.all_parts(id));
                }
                g
            }
        };
    }
    let mut found = std::mem::take(&mut under[h.root]);
    for g in &mut found {
        g.sort_unstable();
    }
    let recovered = expected
        .iter()
        .filter(|e| {
            let mut e = e.to_vec();
            e.sort_unstable();
            found.contains(&e)
        })
        .count();
    SymmetryRecovery {
        recovered,
        expected: expected.len(),
        found: found.len(),
        max_instance_error: max_err,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::structure::synthetic::{chair, random_chair, random_structured};
    use nalgebra::Rotation3;

    fn opts() -> BuildOptions {
        BuildOptions::default()
    }

    /// Every symmetry node has explicit copies and reproduces them (corner distance below
    /// `rel` times the shape diagonal), nested or not.
    fn assert_instances_match(h: &Hierarchy, boxes: &[Obb], rel: f64) {
        let diag = shape_diagonal(boxes);
        for id in h.post_order() {
            let Node::Sym {
                child,
                symmetry,
                copies,
            } = &h.nodes[id]
            else {
                continue;
            };
            let gen = h.all_parts(*child);
            assert_eq!(copies.len(), (symmetry.count() as usize - 1) * gen.len());
            for (k, g, c) in h.sym_instances(id) {
                let image = symmetry.apply(&boxes[g], k);
                let err = box_match_distance(&image, &boxes[c]);
                assert!(
                    err <= rel * diag,
                    "node {id}: instance {k} of part {g} vs {c}: {err}"
                );
            }
        }
    }

    /// (symmetry, generator parts, copies) of every symmetry node, in post-order.
    fn sym_groups(h: &Hierarchy) -> Vec<(Symmetry, Vec<usize>, Vec<usize>)> {
        h.post_order()
            .into_iter()
            .filter_map(|id| match &h.nodes[id] {
                Node::Sym {
                    child,
                    symmetry,
                    copies,
                } => Some((*symmetry, h.all_parts(*child), copies.clone())),
                _ => None,
            })
            .collect()
    }

    #[test]
    fn box_match_ignores_axis_order_and_sign() {
        let a = Obb::axis_aligned(Vec3::new(1.0, 2.0, 3.0), Vec3::new(0.1, 0.2, 0.3));
        // Same solid with axes (y, -x, z) and lengths permuted to match.
        let b = Obb::from_frame(a.center, Vec3::new(0.2, 0.1, 0.3), Vec3::y(), -Vec3::x());
        assert!(box_match_distance(&a, &b) < 1e-15);
        let c = a.translated(&Vec3::new(0.0, 0.0, 0.05));
        assert!((box_match_distance(&a, &c) - 0.05).abs() < 1e-12);
        // A 90-degree turn of a non-square box moves corners by the length difference.
        let d = Obb::axis_aligned(a.center, Vec3::new(0.2, 0.1, 0.3));
        assert!((box_match_distance(&a, &d) - 0.05 * 2f64.sqrt()).abs() < 1e-12);
    }

    #[test]
    fn chair_legs_nest_under_one_symmetry_node() {
        let s = chair(true);
        let h = build_hierarchy(&s.boxes, &opts());
        h.validate(s.boxes.len()).unwrap();
        assert_instances_match(&h, &s.boxes, 1e-9);
        let groups = sym_groups(&h);
        let got: Vec<(&str, Vec<usize>, Vec<usize>)> = groups
            .iter()
            .map(|(s, g, c)| (s.kind_name(), g.clone(), c.clone()))
            .collect();
        // The front legs mirrored in x, that pair mirrored in z (legs 4 and 5 realise its
        // instance: 4 is the image of 2, 5 of 3), and the arms.
        assert_eq!(
            got,
            vec![
                ("reflect", vec![2], vec![3]),
                ("reflect", vec![2, 3], vec![4, 5]),
                ("reflect", vec![6], vec![7]),
            ]
        );
        let planes: Vec<(Vec3, Vec3)> = groups
            .iter()
            .map(|(s, _, _)| match s {
                Symmetry::Reflect { normal, point } => (*normal, *point),
                other => panic!("{other:?}"),
            })
            .collect();
        assert!((planes[0].0 - Vec3::x()).norm() < 1e-12 && planes[0].1.x.abs() < 1e-12);
        assert!((planes[1].0 - Vec3::z()).norm() < 1e-12 && planes[1].1.z.abs() < 1e-12);
        assert!((planes[2].0 - Vec3::x()).norm() < 1e-12 && planes[2].1.x.abs() < 1e-12);
        // ONE node holds all four legs.
        let legs = (0..h.nodes.len())
            .filter(|&id| matches!(h.nodes[id], Node::Sym { .. }))
            .filter(|&id| {
                let mut p = h.all_parts(id);
                p.sort_unstable();
                p == [2, 3, 4, 5]
            })
            .count();
        assert_eq!(legs, 1);
        // Seat, back, front-left leg, arm; three symmetry nodes; three adjacency nodes.
        assert_eq!(h.type_counts(), (4, 3, 3));
        let r = evaluate_symmetry_recovery(&h, &s.boxes, &s.groups);
        assert_eq!((r.recovered, r.expected, r.found), (4, 4, 4));
        assert!(r.max_instance_error < 1e-12);
        assert_eq!(h.depth(), 5);
        // The placed boxes are the parts themselves.
        let shape = crate::structure::Shape::new(
            "c",
            s.boxes
                .iter()
                .map(|&b| crate::structure::Part::from_obb(b))
                .collect(),
            Some(h),
        );
        assert_eq!(shape.placed_boxes().len(), s.boxes.len());
    }

    #[test]
    fn nesting_can_be_switched_off() {
        let s = chair(true);
        let o = BuildOptions {
            nested: false,
            ..opts()
        };
        let h = build_hierarchy(&s.boxes, &o);
        h.validate(s.boxes.len()).unwrap();
        let got: Vec<(Vec<usize>, Vec<usize>)> = sym_groups(&h).into_iter().map(|(_, g, c)| (g, c)).collect();
        assert_eq!(got.len(), 3);
        assert!(got.iter().all(|(g, c)| g.len() == 1 && c.len() == 1));
        assert_eq!(h.type_counts(), (5, 4, 3));
    }

    #[test]
    fn shuffled_chairs_nest_legs_whatever_the_part_order() {
        for seed in 0..20 {
            let s = chair(true).shuffled(seed);
            let h = build_hierarchy(&s.boxes, &opts());
            h.validate(s.boxes.len()).unwrap();
            assert_instances_match(&h, &s.boxes, 1e-9);
            let r = evaluate_symmetry_recovery(&h, &s.boxes, &s.groups);
            assert_eq!(
                (r.recovered, r.found),
                (4, 4),
                "seed {seed}: {:?}",
                sym_groups(&h)
            );
        }
    }

    #[test]
    fn grids_nest_rows_of_rows() {
        // A 4 x 3 grid of equal cubes: rows of 4, then a row of 3 rows, all under one node.
        let unit = Obb::axis_aligned(Vec3::zeros(), Vec3::repeat(1.0));
        let grid: Vec<Obb> = (0..12)
            .map(|i| unit.translated(&Vec3::new((i % 4) as f64 * 1.5, 0.0, (i / 4) as f64 * 2.5)))
            .collect();
        let h = build_hierarchy(&grid, &opts());
        h.validate(12).unwrap();
        assert_instances_match(&h, &grid, 1e-9);
        let Node::Sym { child, symmetry, .. } = &h.nodes[h.root] else {
            panic!("{h:?}")
        };
        let Symmetry::Translate {
            displacement,
            count: 3,
        } = symmetry
        else {
            panic!("{symmetry:?}")
        };
        assert!((displacement - Vec3::new(0.0, 0.0, 2.5)).norm() < 1e-12);
        let Node::Sym { symmetry: inner, .. } = &h.nodes[*child] else {
            panic!("{h:?}")
        };
        assert_eq!(inner.count(), 4);
        assert_eq!(h.all_parts(h.root), (0..12).collect::<Vec<_>>());
    }

    #[test]
    fn equal_assemblies_formed_while_merging_become_a_group() {
        // Two modules (a post with a cap on it) side by side. Without part groups (as if single
        // parts had not paired up) the modules form by merging, and the second one is then
        // recognised as the mirror image of the first.
        let post = Obb::axis_aligned(Vec3::new(0.5, 0.5, 0.0), Vec3::new(0.1, 1.0, 0.1));
        let cap = Obb::axis_aligned(Vec3::new(0.55, 1.05, 0.0), Vec3::new(0.3, 0.1, 0.2));
        let mirror = Symmetry::Reflect {
            normal: Vec3::x(),
            point: Vec3::zeros(),
        };
        let boxes = vec![post, cap, mirror.apply(&cap, 1), mirror.apply(&post, 1)];
        let o = opts();
        let ctx = Ctx::new(&boxes, &o);
        let h = merge_nodes(&ctx, &[]);
        h.validate(4).unwrap();
        assert_instances_match(&h, &boxes, 1e-9);
        let Node::Sym {
            child,
            symmetry,
            copies,
        } = &h.nodes[h.root]
        else {
            panic!("{h:?}")
        };
        assert!(matches!(h.nodes[*child], Node::Adj { .. }));
        assert_eq!(symmetry.kind_name(), "reflect");
        assert_eq!((h.all_parts(*child), copies.clone()), (vec![0, 1], vec![3, 2]));
        // The full builder pairs the single parts first, then nests nothing (the two pairs
        // differ).
        let h = build_hierarchy(&boxes, &o);
        assert_eq!(h.type_counts(), (2, 1, 2));
    }

    #[test]
    fn deterministic_and_translation_invariant() {
        for s in [
            chair(true).shuffled(3),
            random_chair(11),
            random_structured(40, 7),
        ] {
            let h = build_hierarchy(&s.boxes, &opts());
            assert_eq!(h, build_hierarchy(&s.boxes, &opts()));
            let offset = Vec3::new(12.5, -3.25, 7.0);
            let moved = s.translated(&offset);
            let hm = build_hierarchy(&moved.boxes, &opts());
            // Same tree; symmetry parameters moved with the shape.
            let back: Vec<Node> = hm
                .nodes
                .iter()
                .map(|n| match n {
                    Node::Sym {
                        child,
                        symmetry,
                        copies,
                    } => Node::Sym {
                        child: *child,
                        symmetry: symmetry.transformed(&nalgebra::Matrix3::identity(), &-offset),
                        copies: copies.clone(),
                    },
                    other => other.clone(),
                })
                .collect();
            assert_eq!(h.root, hm.root);
            assert_eq!(h.nodes.len(), back.len());
            for (a, b) in h.nodes.iter().zip(&back) {
                match (a, b) {
                    (
                        Node::Sym {
                            child: ca,
                            symmetry: sa,
                            copies: pa,
                        },
                        Node::Sym {
                            child: cb,
                            symmetry: sb,
                            copies: pb,
                        },
                    ) => {
                        assert_eq!((ca, pa), (cb, pb));
                        assert_eq!(sa.kind_name(), sb.kind_name());
                        for part in h.all_parts(*ca) {
                            for k in 1..sa.count() {
                                let (x, y) = (sa.apply(&s.boxes[part], k), sb.apply(&s.boxes[part], k));
                                assert!(x.max_param_diff(&y) < 1e-9);
                            }
                        }
                    }
                    _ => assert_eq!(a, b),
                }
            }
        }
    }

    #[test]
    fn rotation_ring_and_translation_row() {
        // Five tilted feet around a vertical axis through (1, 0, 2), plus a hub.
        let foot = Obb::axis_aligned(Vec3::new(1.3, 0.1, 2.0), Vec3::new(0.5, 0.05, 0.08)).rotated_about(
            &Rotation3::from_axis_angle(&Vec3::z_axis(), 0.2),
            &Vec3::new(1.3, 0.1, 2.0),
        );
        let ring = Symmetry::Rotate {
            axis: Vec3::y(),
            point: Vec3::new(1.0, 0.0, 2.0),
            count: 5,
        };
        let mut boxes = vec![Obb::axis_aligned(Vec3::new(1.0, 0.1, 2.0), Vec3::repeat(0.12))];
        boxes.extend(ring.expand(&foot));
        // Four slats in a row, each touching a rail.
        let slat = Obb::axis_aligned(Vec3::new(0.0, 0.6, 2.0), Vec3::new(0.03, 0.5, 0.02));
        let row = Symmetry::Translate {
            displacement: Vec3::new(0.1, 0.0, 0.0),
            count: 4,
        };
        boxes.push(Obb::axis_aligned(
            Vec3::new(0.15, 0.875, 2.0),
            Vec3::new(0.4, 0.05, 0.05),
        ));
        boxes.extend(row.expand(&slat));
        let groups = detect_symmetry_groups(&boxes, &opts());
        assert_eq!(groups.len(), 2, "{groups:?}");
        let Symmetry::Rotate { axis, point, count } = groups[0].symmetry else {
            panic!("{:?}", groups[0])
        };
        assert_eq!((groups[0].generator, count), (1, 5));
        assert!(axis.cross(&Vec3::y()).norm() < 1e-9);
        assert!((point - Vec3::new(1.0, 0.1, 2.0)).norm() < 1e-9);
        // Instance 1 is the smaller neighbour of the generator (part 2, at +72 degrees).
        assert_eq!(groups[0].copies, vec![2, 3, 4, 5]);
        let Symmetry::Translate { displacement, count } = groups[1].symmetry else {
            panic!("{:?}", groups[1])
        };
        assert_eq!((groups[1].generator, count), (7, 4));
        assert_eq!(groups[1].copies, vec![8, 9, 10]);
        assert!((displacement - Vec3::new(0.1, 0.0, 0.0)).norm() < 1e-12);
        let h = build_hierarchy(&boxes, &opts());
        h.validate(boxes.len()).unwrap();
        assert_instances_match(&h, &boxes, 1e-9);
        assert_eq!(h.type_counts(), (4, 3, 2));
    }

    #[test]
    fn pairs_reflect_unless_only_a_translation_fits() {
        // Upright equal boxes side by side: a reflection explains them.
        let a = Obb::axis_aligned(Vec3::new(-0.3, 0.0, 0.0), Vec3::new(0.1, 0.4, 0.1));
        let b = a.translated(&Vec3::new(0.6, 0.0, 0.0));
        let g = detect_symmetry_groups(&[a, b], &opts());
        assert_eq!(g.len(), 1);
        assert_eq!(g[0].symmetry.kind_name(), "reflect");
        // Tilted parallel boxes: only a translation maps one onto the other.
        let tilt = Rotation3::from_axis_angle(&Vec3::z_axis(), 0.4);
        let a = a.rotated_about(&tilt, &a.center);
        let b = a.translated(&Vec3::new(0.6, 0.0, 0.0));
        let g = detect_symmetry_groups(&[a, b], &opts());
        assert_eq!(g.len(), 1);
        assert_eq!(g[0].symmetry.kind_name(), "translate");
        let mut o = opts();
        o.translation_pairs = false;
        assert!(detect_symmetry_groups(&[a, b], &o).is_empty());
        let h = build_hierarchy(&[a, b], &opts());
        h.validate(2).unwrap();
        assert!(matches!(h.nodes[h.root], Node::Sym { .. }));
    }

    fn grid_like(n: usize) -> Vec<Obb> {
        (0..n)
            .map(|i| Obb::axis_aligned(Vec3::new(i as f64, 0.0, 0.0), Vec3::new(0.5, 0.7, 0.9)))
            .collect()
    }

    #[test]
    fn degenerate_layouts_never_panic() {
        let unit = Obb::axis_aligned(Vec3::zeros(), Vec3::repeat(1.0));
        // One box.
        let h = build_hierarchy(&[unit], &opts());
        h.validate(1).unwrap();
        assert_eq!(h.nodes, vec![Node::Leaf { part: 0 }]);
        assert!(try_build_hierarchy(&[], &opts()).is_err());
        // Two different boxes, apart.
        let other = Obb::axis_aligned(Vec3::new(5.0, 0.0, 0.0), Vec3::new(1.0, 2.0, 3.0));
        let h = build_hierarchy(&[unit, other], &opts());
        h.validate(2).unwrap();
        assert_eq!(h.type_counts(), (2, 1, 0));
        // Identical boxes all in one place: no symmetry, a tree all the same.
        let same = vec![unit; 7];
        let h = build_hierarchy(&same, &opts());
        h.validate(7).unwrap();
        assert_eq!(h.type_counts(), (7, 6, 0));
        // Tiny and huge boxes together, flat boxes, collinear centers, 64 parts.
        let mut mixed = vec![
            Obb::axis_aligned(Vec3::zeros(), Vec3::new(1e-8, 1e-8, 1e-8)),
            Obb::axis_aligned(Vec3::new(1e6, 0.0, 0.0), Vec3::new(1e3, 1e-6, 1e3)),
        ];
        for i in 0..62 {
            mixed.push(Obb::axis_aligned(
                Vec3::new(i as f64, 0.0, 0.0),
                Vec3::new(0.5, 1e-7, 0.5),
            ));
        }
        let h = build_hierarchy(&mixed, &opts());
        h.validate(mixed.len()).unwrap();
        assert_instances_match(&h, &mixed, 0.02);
        // Even a NaN box (which `Obb::new` would reject) gives a valid tree, not a panic.
        let mut nan = grid_like(5);
        nan[2].center.x = f64::NAN;
        build_hierarchy(&nan, &opts()).validate(5).unwrap();
        // Many identical boxes in a row: one long translation.
        let row: Vec<Obb> = (0..40)
            .map(|i| unit.translated(&Vec3::new(2.0 * i as f64, 0.0, 0.0)))
            .collect();
        let g = detect_symmetry_groups(&row, &opts());
        assert_eq!(g.len(), 1);
        assert_eq!(g[0].symmetry.count(), 40);
        build_hierarchy(&row, &opts()).validate(40).unwrap();
        // A 4 x 4 grid of equal cubes (many overlapping candidate groups).
        let grid: Vec<Obb> = (0..16)
            .map(|i| unit.translated(&Vec3::new((i % 4) as f64 * 1.5, 0.0, (i / 4) as f64 * 1.5)))
            .collect();
        let h = build_hierarchy(&grid, &opts());
        h.validate(16).unwrap();
        assert_instances_match(&h, &grid, 0.02);
    }

    #[test]
    fn random_chairs_recover_their_groups() {
        let (mut recovered, mut expected, mut found) = (0, 0, 0);
        for seed in 0..40 {
            let s = random_chair(seed).shuffled(seed + 100);
            let h = build_hierarchy(&s.boxes, &opts());
            h.validate(s.boxes.len()).unwrap();
            assert_instances_match(&h, &s.boxes, opts().match_tol);
            let r = evaluate_symmetry_recovery(&h, &s.boxes, &s.groups);
            if r.recovered != r.expected || r.found != r.expected {
                eprintln!(
                    "seed {seed}: {r:?}\n want {:?}\n got {:?}",
                    s.groups,
                    sym_groups(&h)
                );
            }
            recovered += r.recovered;
            expected += r.expected;
            found += r.found;
        }
        assert_eq!((recovered, found), (expected, expected));
    }

    #[test]
    fn noisy_chairs_still_pair_up() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
        let s = chair(true);
        let diag = shape_diagonal(&s.boxes);
        for _ in 0..10 {
            // Jitter every center, length and axis by up to 0.2% of the diagonal.
            let mut j = |_: usize| rng.random_range(-0.002..0.002) * diag;
            let noisy: Vec<Obb> = s
                .boxes
                .iter()
                .map(|b| {
                    let r = Rotation3::from_euler_angles(j(0), j(0), j(0));
                    Obb::from_frame(
                        b.center + Vec3::from_fn(|k, _| j(k)),
                        b.lengths + Vec3::from_fn(|k, _| j(k)),
                        r * b.axes[0],
                        r * b.axes[1],
                    )
                })
                .collect();
            let h = build_hierarchy(&noisy, &opts());
            h.validate(noisy.len()).unwrap();
            assert_instances_match(&h, &noisy, opts().match_tol);
            let r = evaluate_symmetry_recovery(&h, &noisy, &s.groups);
            assert_eq!((r.recovered, r.found), (4, 4), "{r:?}");
            assert!(r.max_instance_error > 0.0 && r.max_instance_error < 0.01);
        }
    }

    #[test]
    fn random_structured_layouts() {
        for (n, seed) in [(10, 1), (30, 2), (60, 3), (33, 4)] {
            let s = random_structured(n, seed);
            let h = build_hierarchy(&s.boxes, &opts());
            h.validate(n).unwrap();
            assert_instances_match(&h, &s.boxes, opts().match_tol);
            let r = evaluate_symmetry_recovery(&h, &s.boxes, &s.groups);
            assert!(r.recall() >= 0.9 && r.precision() >= 0.9, "{n} {seed}: {r:?}");
        }
    }
}
