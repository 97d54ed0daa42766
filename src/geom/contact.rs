//! Contact queries between oriented boxes: distance, closest points, touching tests, overlap
//! volume and contact graphs.
//!
//! Distances, closest points, intersection tests and penetration depth come from `parry3d-f64`
//! (its cuboid-cuboid queries are SAT-based and exact up to rounding; checked in the tests
//! against a brute-force vertex/edge search). Parry has no polytope-polytope intersection volume,
//! so [`box_intersection`] clips one box by the six half-spaces of the other (exact for boxes).

use super::obb::{bounds_of, Obb, Vec3};
use parry3d_f64::math::{Mat3 as GMat3, Pose, Rot3, Vector as GVec};
use parry3d_f64::query;
use parry3d_f64::shape::Cuboid;

pub(crate) fn to_glam(v: &Vec3) -> GVec {
    GVec::new(v.x, v.y, v.z)
}

pub(crate) fn from_glam(v: GVec) -> Vec3 {
    Vec3::new(v.x, v.y, v.z)
}

/// The box as a parry cuboid placed by a pose (parry works in glam types).
pub(crate) fn to_parry(o: &Obb) -> (Pose, Cuboid) {
    let m = GMat3::from_cols(to_glam(&o.axes[0]), to_glam(&o.axes[1]), to_glam(&o.axes[2]));
    let pose = Pose::from_parts(to_glam(&o.center), Rot3::from_mat3(&m).normalize());
    (pose, Cuboid::new(to_glam(&o.half_lengths())))
}

/// Closest points between two boxes. When the boxes overlap or touch, `distance` is 0 and both
/// points are the same point inside both boxes (the centroid of their intersection, or the
/// touching point), which is what "docking point" fits want.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClosestPoints {
    /// The point of box `a` nearest to box `b`.
    pub on_a: Vec3,
    /// The point of box `b` nearest to box `a`.
    pub on_b: Vec3,
    /// Distance between `on_a` and `on_b`, in shape units; 0 when the boxes overlap or touch.
    pub distance: f64,
}

/// Whether the two boxes share at least one point (touching counts).
pub fn boxes_intersect(a: &Obb, b: &Obb) -> bool {
    let (pa, ca) = to_parry(a);
    let (pb, cb) = to_parry(b);
    // Cuboid-cuboid is always supported by parry's default dispatcher.
    query::intersection_test(&pa, &ca, &pb, &cb)
        .map(|r| r.intersecting)
        .unwrap_or(false)
}

/// Euclidean distance between the two (solid) boxes; 0 when they overlap or touch.
pub fn box_distance(a: &Obb, b: &Obb) -> f64 {
    let (pa, ca) = to_parry(a);
    let (pb, cb) = to_parry(b);
    // The closest-points query measured faster than `query::distance` for cuboids.
    match query::closest_points(&pa, &ca, &pb, &cb, f64::MAX) {
        Ok(query::ClosestPoints::WithinMargin(p, q)) => (p - q).length(),
        _ => 0.0,
    }
}

/// Whether the boxes are within `tol` (an absolute length) of each other.
pub fn boxes_touch(a: &Obb, b: &Obb, tol: f64) -> bool {
    if aabb_gap(a, b) > tol {
        return false;
    }
    !apart_along_faces(a, b, tol) && (within_by_projection(a, b, tol) || box_distance(a, b) <= tol)
}

/// The point of the solid box nearest to `p`.
fn clamp_to_box(o: &Obb, p: &Vec3) -> Vec3 {
    let local = o.to_local(p);
    let half = o.lengths * 0.5;
    let c = Vec3::from_fn(|k, _| local[k].clamp(-half[k], half[k]));
    o.center + o.axes[0] * c.x + o.axes[1] * c.y + o.axes[2] * c.z
}

/// The largest gap between the boxes along one of their face normals: a lower bound of
/// [`box_distance`] (the distance is at least the gap along any direction).
fn face_gap(a: &Obb, b: &Obb) -> f64 {
    let d = b.center - a.center;
    let (ha, hb) = (a.lengths * 0.5, b.lengths * 0.5);
    a.axes
        .iter()
        .chain(b.axes.iter())
        .map(|l| {
            let ra: f64 = (0..3).map(|k| ha[k] * l.dot(&a.axes[k]).abs()).sum();
            let rb: f64 = (0..3).map(|k| hb[k] * l.dot(&b.axes[k]).abs()).sum();
            l.dot(&d).abs() - ra - rb
        })
        .fold(0.0, f64::max)
}

/// The gap between two axis-aligned bounds (0 when they overlap).
fn gap_of_bounds(a: &(Vec3, Vec3), b: &(Vec3, Vec3)) -> f64 {
    Vec3::from_fn(|k, _| (b.0[k] - a.1[k]).max(a.0[k] - b.1[k]).max(0.0)).norm()
}

/// A cheap sufficient test of `box_distance(a, b) > tol` ([`face_gap`]).
fn apart_along_faces(a: &Obb, b: &Obb, tol: f64) -> bool {
    face_gap(a, b) > tol
}

/// A cheap sufficient test of `box_distance(a, b) <= tol`: alternating projections between the
/// boxes give points of each whose distance bounds the boxes' from above (exact for boxes
/// facing each other, as parts in contact mostly do).
fn within_by_projection(a: &Obb, b: &Obb, tol: f64) -> bool {
    let mut p = clamp_to_box(a, &b.center);
    for _ in 0..3 {
        let q = clamp_to_box(b, &p);
        if (p - q).norm() <= tol {
            return true;
        }
        p = clamp_to_box(a, &q);
    }
    false
}

/// Connected groups of boxes within `tol` (absolute) of each other, each ascending, ordered
/// by their smallest box: [`ContactGraph::components`] of [`ContactGraph::build_abs`] without
/// the distances, so most pairs need no exact query (what the contact guard asks for).
pub fn contact_components(boxes: &[Obb], tol: f64) -> Vec<Vec<usize>> {
    let n = boxes.len();
    let bounds: Vec<(Vec3, Vec3)> = boxes.iter().map(Obb::aabb).collect();
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|&a, &b| bounds[a].0.x.total_cmp(&bounds[b].0.x).then(a.cmp(&b)));
    // Union-find as the sweep goes: a pair already in one group needs no test (dense,
    // overlapping layouts have tens of candidate pairs per box).
    let mut parent: Vec<usize> = (0..n).collect();
    fn find(p: &mut [usize], mut i: usize) -> usize {
        while p[i] != i {
            p[i] = p[p[i]];
            i = p[i];
        }
        i
    }
    for (pos, &i) in order.iter().enumerate() {
        let (la, ha) = bounds[i];
        for &j in &order[pos + 1..] {
            let (lb, hb) = bounds[j];
            if lb.x - ha.x > tol {
                break;
            }
            let (ri, rj) = (find(&mut parent, i), find(&mut parent, j));
            if ri == rj {
                continue;
            }
            let gap = Vec3::from_fn(|k, _| (lb[k] - ha[k]).max(la[k] - hb[k]).max(0.0));
            if gap.norm() > tol {
                continue;
            }
            let (x, y) = (&boxes[i.min(j)], &boxes[i.max(j)]);
            if !apart_along_faces(x, y, tol) && (within_by_projection(x, y, tol) || box_distance(x, y) <= tol)
            {
                parent[ri.max(rj)] = ri.min(rj);
            }
        }
    }
    let mut comps: Vec<Vec<usize>> = Vec::new();
    let mut slot = vec![usize::MAX; n];
    for i in 0..n {
        let r = find(&mut parent, i);
        if slot[r] == usize::MAX {
            slot[r] = comps.len();
            comps.push(Vec::new());
        }
        comps[slot[r]].push(i);
    }
    comps
}

/// How many pairs of boxes touch within `tol` (absolute), as [`boxes_touch`] tests them; a
/// sweep along x as a broad phase, so most pairs need no exact query.
pub fn touching_pairs(boxes: &[Obb], tol: f64) -> usize {
    let bounds: Vec<(Vec3, Vec3)> = boxes.iter().map(Obb::aabb).collect();
    let mut order: Vec<usize> = (0..boxes.len()).collect();
    order.sort_by(|&a, &b| bounds[a].0.x.total_cmp(&bounds[b].0.x).then(a.cmp(&b)));
    let mut n = 0;
    for (pos, &i) in order.iter().enumerate() {
        for &j in &order[pos + 1..] {
            if bounds[j].0.x - bounds[i].1.x > tol {
                break;
            }
            if gap_of_bounds(&bounds[i], &bounds[j]) > tol {
                continue;
            }
            let (x, y) = (&boxes[i.min(j)], &boxes[i.max(j)]);
            if !apart_along_faces(x, y, tol) && (within_by_projection(x, y, tol) || box_distance(x, y) <= tol)
            {
                n += 1;
            }
        }
    }
    n
}

/// Closest points of two boxes (see [`ClosestPoints`]).
pub fn closest_points(a: &Obb, b: &Obb) -> ClosestPoints {
    let (pa, ca) = to_parry(a);
    let (pb, cb) = to_parry(b);
    match query::closest_points(&pa, &ca, &pb, &cb, f64::MAX) {
        Ok(query::ClosestPoints::WithinMargin(p, q)) => {
            let (on_a, on_b) = (from_glam(p), from_glam(q));
            ClosestPoints {
                on_a,
                on_b,
                distance: (on_a - on_b).norm(),
            }
        }
        _ => {
            // Overlapping or touching: a common point. The clipped intersection has a centroid
            // unless it is flat (touching faces/edges), where parry's contact points coincide.
            let p = match box_intersection(a, b) {
                Some(i) if i.volume > 0.0 => i.centroid,
                _ => match query::contact(&pa, &ca, &pb, &cb, 0.0) {
                    Ok(Some(c)) => from_glam((c.point1 + c.point2) * 0.5),
                    _ => (a.center + b.center) * 0.5,
                },
            };
            ClosestPoints {
                on_a: p,
                on_b: p,
                distance: 0.0,
            }
        }
    }
}

/// Separation when positive, minus the penetration depth (the length of the shortest
/// translation that separates the boxes) when they overlap.
pub fn signed_distance(a: &Obb, b: &Obb) -> f64 {
    let d = box_distance(a, b);
    if d > 0.0 {
        d
    } else {
        -penetration_depth(a, b)
    }
}

/// Length of the shortest translation separating two boxes (0 when they are apart or touch).
///
/// Own SAT rather than parry's `contact`: for convex polytopes the minimum translation lies
/// along one of the 15 box-box SAT axes, and parry's cuboid contact reports 0 for overlapping
/// boxes with coplanar faces (common for axis-aligned parts).
pub fn penetration_depth(a: &Obb, b: &Obb) -> f64 {
    let (ha, hb) = (a.half_lengths(), b.half_lengths());
    let t = b.center - a.center;
    let overlap = |l: &Vec3| {
        let ra: f64 = (0..3).map(|k| ha[k] * l.dot(&a.axes[k]).abs()).sum();
        let rb: f64 = (0..3).map(|k| hb[k] * l.dot(&b.axes[k]).abs()).sum();
        ra + rb - l.dot(&t).abs()
    };
    let mut depth = f64::MAX;
    for k in 0..3 {
        depth = depth.min(overlap(&a.axes[k])).min(overlap(&b.axes[k]));
        for j in 0..3 {
            if let Some(l) = a.axes[k].cross(&b.axes[j]).try_normalize(1e-9) {
                depth = depth.min(overlap(&l));
            }
        }
    }
    depth.max(0.0)
}

/// Gap between the axis-aligned bounds of two boxes (0 when they overlap): a cheap lower
/// bound of [`box_distance`].
pub fn aabb_gap(a: &Obb, b: &Obb) -> f64 {
    let (la, ha) = a.aabb();
    let (lb, hb) = b.aabb();
    let gap = Vec3::from_fn(|k, _| (lb[k] - ha[k]).max(la[k] - hb[k]).max(0.0));
    gap.norm()
}

/// The intersection of two boxes as a convex solid.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Intersection {
    /// Volume of the common solid, in cubed shape units; 0 for a flat contact.
    pub volume: f64,
    /// Centre of mass of the common solid (the mean of its vertices when it is flat).
    pub centroid: Vec3,
}

/// Exact volume of the intersection of two boxes.
pub fn overlap_volume(a: &Obb, b: &Obb) -> f64 {
    box_intersection(a, b).map_or(0.0, |i| i.volume)
}

/// Exact intersection of two boxes (`None` when they are disjoint; a flat contact has volume
/// 0). Clips `a`'s faces by the six half-spaces of `b` and integrates the resulting convex
/// polyhedron.
pub fn box_intersection(a: &Obb, b: &Obb) -> Option<Intersection> {
    let scale = a.diagonal().max(b.diagonal());
    let eps = 1e-12 * scale.max(a.center.amax()).max(b.center.amax());
    let mut faces = box_faces(a);
    let h = b.half_lengths();
    for k in 0..3 {
        for s in [1.0, -1.0] {
            let n = b.axes[k] * s;
            let d = n.dot(&b.center) + h[k];
            faces = clip(faces, &n, d, eps);
            if faces.is_empty() {
                return None;
            }
        }
    }
    Some(integrate(&faces))
}

/// A convex polygon, vertices in cyclic order.
struct Face {
    verts: Vec<Vec3>,
}

fn box_faces(o: &Obb) -> Vec<Face> {
    let c = o.corners();
    let mut faces = Vec::with_capacity(6);
    for k in 0..3 {
        let (u, v) = ((k + 1) % 3, (k + 2) % 3);
        for side in 0..2 {
            // Corners with bit k == side, walked around the face in the (u, v) plane.
            let idx = |bu: usize, bv: usize| side << k | bu << u | bv << v;
            let verts = vec![c[idx(0, 0)], c[idx(1, 0)], c[idx(1, 1)], c[idx(0, 1)]];
            faces.push(Face { verts });
        }
    }
    faces
}

/// Keeps the part of a convex polyhedron (given by its faces) with `n . x <= d`, closing the
/// cut with a cap face.
fn clip(faces: Vec<Face>, n: &Vec3, d: f64, eps: f64) -> Vec<Face> {
    let mut out = Vec::with_capacity(faces.len() + 1);
    let mut cap: Vec<Vec3> = Vec::new();
    // A face lying in the plane means nothing is cut (the solid is convex): no cap then.
    let mut coplanar = false;
    for face in faces {
        let m = face.verts.len();
        let dist: Vec<f64> = face.verts.iter().map(|p| n.dot(p) - d).collect();
        if dist.iter().all(|&x| x <= eps) {
            coplanar |= dist.iter().all(|&x| x >= -eps);
            cap.extend(
                face.verts
                    .iter()
                    .zip(&dist)
                    .filter(|(_, &x)| x >= -eps)
                    .map(|(p, _)| *p),
            );
            out.push(face);
            continue;
        }
        let mut verts = Vec::with_capacity(m + 1);
        for i in 0..m {
            let (p, q) = (face.verts[i], face.verts[(i + 1) % m]);
            let (dp, dq) = (dist[i], dist[(i + 1) % m]);
            if dp <= eps {
                verts.push(p);
                if dp >= -eps {
                    cap.push(p);
                }
            }
            if (dp < -eps && dq > eps) || (dp > eps && dq < -eps) {
                let x = p + (q - p) * (dp / (dp - dq));
                verts.push(x);
                cap.push(x);
            }
        }
        if verts.len() >= 3 {
            out.push(Face { verts });
        }
    }
    if out.is_empty() || coplanar {
        return out;
    }
    let cap = order_polygon(dedup(cap, eps.max(1e-15) * 16.0), n);
    if cap.len() >= 3 {
        out.push(Face { verts: cap });
    }
    out
}

fn dedup(points: Vec<Vec3>, eps: f64) -> Vec<Vec3> {
    let mut out: Vec<Vec3> = Vec::with_capacity(points.len());
    for p in points {
        if !out.iter().any(|q| (p - q).norm() <= eps) {
            out.push(p);
        }
    }
    out
}

/// Sorts coplanar points of a convex polygon by angle around their mean, seen along `n`.
fn order_polygon(mut pts: Vec<Vec3>, n: &Vec3) -> Vec<Vec3> {
    if pts.len() < 3 {
        return pts;
    }
    let c = pts.iter().sum::<Vec3>() / pts.len() as f64;
    let u = (pts[0] - c)
        .try_normalize(1e-300)
        .unwrap_or_else(|| n.cross(&Vec3::x()));
    let v = n.cross(&u);
    pts.sort_by(|p, q| {
        let ap = (p - c).dot(&v).atan2((p - c).dot(&u));
        let aq = (q - c).dot(&v).atan2((q - c).dot(&u));
        ap.total_cmp(&aq)
    });
    pts
}

/// Volume and centroid of a closed convex polyhedron from its faces (cones from an inner point).
fn integrate(faces: &[Face]) -> Intersection {
    let count: usize = faces.iter().map(|f| f.verts.len()).sum();
    let r = faces.iter().flat_map(|f| f.verts.iter()).sum::<Vec3>() / count.max(1) as f64;
    let mut volume = 0.0;
    let mut moment = Vec3::zeros();
    for f in faces {
        let v0 = f.verts[0];
        for w in f.verts[1..].windows(2) {
            let (v1, v2) = (w[0], w[1]);
            let vol = ((v0 - r).dot(&(v1 - r).cross(&(v2 - r))) / 6.0).abs();
            volume += vol;
            moment += (r + v0 + v1 + v2) * (vol / 4.0);
        }
    }
    let centroid = if volume > 0.0 { moment / volume } else { r };
    Intersection { volume, centroid }
}

/// Length of the diagonal of the axis-aligned bounds of all boxes (0 for none): the scale that
/// relative tolerances refer to.
pub fn shape_diagonal(boxes: &[Obb]) -> f64 {
    bounds_of(boxes).map_or(0.0, |(lo, hi)| (hi - lo).norm())
}

/// The edge lengths of a minimum spanning tree of the box distances ([`box_distance`]), in
/// the order Prim's algorithm adds them (empty for fewer than two boxes): how far apart the
/// pieces of a shape are, however they are grouped. Dense Prim (shapes have tens of boxes),
/// with the bounds' gap as a cheap lower bound that skips most exact distances.
pub fn spanning_tree_gaps(boxes: &[Obb]) -> Vec<f64> {
    let n = boxes.len();
    if n < 2 {
        return Vec::new();
    }
    let bounds: Vec<(Vec3, Vec3)> = boxes.iter().map(Obb::aabb).collect();
    let mut in_tree = vec![false; n];
    let mut best = vec![f64::INFINITY; n];
    let mut out = Vec::with_capacity(n - 1);
    let mut next = 0;
    for step in 0..n {
        in_tree[next] = true;
        if step > 0 {
            out.push(best[next]);
        }
        let mut pick = None;
        for i in 0..n {
            if in_tree[i] {
                continue;
            }
            // Lower bounds first: the exact distance only where it could lower `best`.
            if gap_of_bounds(&bounds[next], &bounds[i]) < best[i]
                && face_gap(&boxes[next], &boxes[i]) < best[i]
            {
                best[i] = best[i].min(box_distance(&boxes[next], &boxes[i]));
            }
            if pick.is_none_or(|p: usize| best[i] < best[p]) {
                pick = Some(i);
            }
        }
        match pick {
            Some(p) => next = p,
            None => break,
        }
    }
    out
}

/// One edge of a [`ContactGraph`]: boxes `a < b` at `distance` apart.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContactEdge {
    /// Index of the first box (the smaller index).
    pub a: usize,
    /// Index of the second box (the larger index).
    pub b: usize,
    /// Distance between the two solid boxes ([`box_distance`]), in shape units.
    pub distance: f64,
}

/// Boxes within a tolerance of each other.
#[derive(Debug, Clone, PartialEq)]
pub struct ContactGraph {
    /// Number of boxes the graph was built over; box indices run `0..num_boxes`.
    pub num_boxes: usize,
    /// Absolute tolerance the edges were built with.
    pub tolerance: f64,
    /// Sorted by `(a, b)`.
    pub edges: Vec<ContactEdge>,
}

impl ContactGraph {
    /// Edges between boxes at most `rel_tol * shape_diagonal(boxes)` apart.
    pub fn build(boxes: &[Obb], rel_tol: f64) -> ContactGraph {
        Self::build_abs(boxes, rel_tol * shape_diagonal(boxes))
    }

    /// Edges between boxes at most `tol` (absolute) apart, ordered by `(a, b)`. A sweep over
    /// the boxes' bounds along x is the broad phase, so the exact distance is computed only for
    /// pairs whose bounds come within `tol` (near-linear for real layouts).
    pub fn build_abs(boxes: &[Obb], tol: f64) -> ContactGraph {
        let bounds: Vec<(Vec3, Vec3)> = boxes.iter().map(Obb::aabb).collect();
        let mut order: Vec<usize> = (0..boxes.len()).collect();
        order.sort_by(|&a, &b| bounds[a].0.x.total_cmp(&bounds[b].0.x).then(a.cmp(&b)));
        let mut edges = Vec::new();
        for (pos, &i) in order.iter().enumerate() {
            let (la, ha) = bounds[i];
            for &j in &order[pos + 1..] {
                let (lb, hb) = bounds[j];
                if lb.x - ha.x > tol {
                    break;
                }
                let gap = Vec3::from_fn(|k, _| (lb[k] - ha[k]).max(la[k] - hb[k]).max(0.0));
                if gap.norm() > tol {
                    continue;
                }
                let (a, b) = (i.min(j), i.max(j));
                let distance = box_distance(&boxes[a], &boxes[b]);
                if distance <= tol {
                    edges.push(ContactEdge { a, b, distance });
                }
            }
        }
        edges.sort_by_key(|e| (e.a, e.b));
        ContactGraph {
            num_boxes: boxes.len(),
            tolerance: tol,
            edges,
        }
    }

    /// Neighbours of box `i`, ascending.
    pub fn neighbors(&self, i: usize) -> Vec<usize> {
        let mut n: Vec<usize> = self
            .edges
            .iter()
            .filter_map(|e| {
                if e.a == i {
                    Some(e.b)
                } else if e.b == i {
                    Some(e.a)
                } else {
                    None
                }
            })
            .collect();
        n.sort_unstable();
        n
    }

    /// Connected components, each ascending, ordered by their smallest box.
    pub fn components(&self) -> Vec<Vec<usize>> {
        let mut parent: Vec<usize> = (0..self.num_boxes).collect();
        fn find(p: &mut [usize], mut i: usize) -> usize {
            while p[i] != i {
                p[i] = p[p[i]];
                i = p[i];
            }
            i
        }
        for e in &self.edges {
            let (ra, rb) = (find(&mut parent, e.a), find(&mut parent, e.b));
            if ra != rb {
                parent[ra.max(rb)] = ra.min(rb);
            }
        }
        let mut comps: Vec<Vec<usize>> = Vec::new();
        let mut slot = vec![usize::MAX; self.num_boxes];
        for i in 0..self.num_boxes {
            let r = find(&mut parent, i);
            if slot[r] == usize::MAX {
                slot[r] = comps.len();
                comps.push(Vec::new());
            }
            comps[slot[r]].push(i);
        }
        comps
    }

    /// Whether all boxes form one component (true for zero or one box).
    pub fn is_connected(&self) -> bool {
        self.components().len() <= 1
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Rotation3;
    use rand::{Rng, SeedableRng};
    use std::f64::consts::{FRAC_PI_4, SQRT_2};

    fn cube(c: [f64; 3], side: f64) -> Obb {
        Obb::axis_aligned(c.into(), Vec3::repeat(side))
    }

    fn rotated_z(o: Obb, angle: f64) -> Obb {
        o.rotated_about(&Rotation3::from_axis_angle(&Vec3::z_axis(), angle), &o.center)
    }

    /// Reference distance by brute force over features: for disjoint convex polytopes the
    /// minimum is reached vertex-to-solid or edge-to-edge.
    fn brute_distance(a: &Obb, b: &Obb) -> f64 {
        fn point_box(p: &Vec3, o: &Obb) -> Vec3 {
            let l = o.to_local(p);
            let h = o.half_lengths();
            o.to_world(&Vec3::from_fn(|k, _| l[k].clamp(-h[k], h[k])))
        }
        fn edges(o: &Obb) -> Vec<(Vec3, Vec3)> {
            let c = o.corners();
            let mut v = vec![];
            for i in 0..8 {
                for k in 0..3 {
                    if i >> k & 1 == 0 {
                        v.push((c[i], c[i | 1 << k]));
                    }
                }
            }
            v
        }
        fn seg_seg(p1: Vec3, q1: Vec3, p2: Vec3, q2: Vec3) -> f64 {
            // Clamped closest parameters (Ericson, Real-Time Collision Detection 5.1.9).
            let (d1, d2, r) = (q1 - p1, q2 - p2, p1 - p2);
            let (a, e, f) = (d1.dot(&d1), d2.dot(&d2), d2.dot(&r));
            let (b, c) = (d1.dot(&d2), d1.dot(&r));
            let den = a * e - b * b;
            let mut s = if den > 1e-14 {
                ((b * f - c * e) / den).clamp(0.0, 1.0)
            } else {
                0.0
            };
            let mut t = (b * s + f) / e;
            if t < 0.0 {
                t = 0.0;
                s = (-c / a).clamp(0.0, 1.0);
            } else if t > 1.0 {
                t = 1.0;
                s = ((b - c) / a).clamp(0.0, 1.0);
            }
            (p1 + d1 * s - p2 - d2 * t).norm()
        }
        let mut best = f64::MAX;
        for p in a.corners() {
            best = best.min((point_box(&p, b) - p).norm());
        }
        for p in b.corners() {
            best = best.min((point_box(&p, a) - p).norm());
        }
        for (p, q) in edges(a) {
            for (r, s) in edges(b) {
                best = best.min(seg_seg(p, q, r, s));
            }
        }
        best
    }

    fn random_box(rng: &mut rand_chacha::ChaCha8Rng) -> Obb {
        let mut r = || rng.random_range(-3.0..3.0);
        let rot = Rotation3::from_euler_angles(r(), r(), r());
        let c = Vec3::new(r(), r(), r()) * 0.7;
        let l = Vec3::new(r(), r(), r()).abs() * 0.4 + Vec3::repeat(0.05);
        Obb::from_frame(c, l, rot * Vec3::x(), rot * Vec3::y())
    }

    #[test]
    fn separated_along_an_axis() {
        let a = cube([0.0, 0.0, 0.0], 1.0);
        let b = cube([3.0, 0.2, -0.1], 1.0);
        assert!((box_distance(&a, &b) - 2.0).abs() < 1e-12);
        let cp = closest_points(&a, &b);
        assert!((cp.distance - 2.0).abs() < 1e-12);
        assert!((cp.on_a.x - 0.5).abs() < 1e-12 && (cp.on_b.x - 2.5).abs() < 1e-12);
        assert!((cp.on_a.yz() - cp.on_b.yz()).norm() < 1e-12);
        assert!(a.contains(&cp.on_a, 1e-9) && b.contains(&cp.on_b, 1e-9));
        assert!(!boxes_intersect(&a, &b));
        assert!(!boxes_touch(&a, &b, 1.99) && boxes_touch(&a, &b, 2.01));
        assert_eq!(overlap_volume(&a, &b), 0.0);
        assert!((signed_distance(&a, &b) - 2.0).abs() < 1e-9);
        // Diagonal offset: gaps of 1 in x and y.
        let c = cube([2.0, 2.0, 0.0], 1.0);
        assert!((box_distance(&a, &c) - SQRT_2).abs() < 1e-12);
    }

    #[test]
    fn rotated_box_vertex_to_face() {
        let a = cube([0.0, 0.0, 0.0], 1.0);
        // A unit cube turned 45 degrees about z points an edge at `a`: nearest x = 2 - sqrt(2)/2.
        let b = rotated_z(cube([2.0, 0.0, 0.0], 1.0), FRAC_PI_4);
        let want = 2.0 - SQRT_2 / 2.0 - 0.5;
        assert!((box_distance(&a, &b) - want).abs() < 1e-12);
        let cp = closest_points(&a, &b);
        assert!((cp.on_b.x - (2.0 - SQRT_2 / 2.0)).abs() < 1e-12);
        assert!(cp.on_b.y.abs() < 1e-12);
    }

    #[test]
    fn touching_faces() {
        let a = cube([0.0, 0.0, 0.0], 1.0);
        let b = Obb::axis_aligned(Vec3::new(1.0, 0.3, 0.0), Vec3::new(1.0, 0.5, 2.0));
        assert_eq!(box_distance(&a, &b), 0.0);
        assert!(boxes_intersect(&a, &b));
        assert!(boxes_touch(&a, &b, 0.0));
        assert!(overlap_volume(&a, &b).abs() < 1e-12);
        let cp = closest_points(&a, &b);
        assert_eq!(cp.distance, 0.0);
        assert!(a.contains(&cp.on_a, 1e-9) && b.contains(&cp.on_a, 1e-9));
        assert!(signed_distance(&a, &b).abs() < 1e-9);
    }

    #[test]
    fn nested_and_overlapping_boxes() {
        let big = cube([0.0, 0.0, 0.0], 2.0);
        let small = rotated_z(
            Obb::axis_aligned(Vec3::new(0.2, -0.1, 0.3), Vec3::new(0.5, 0.3, 0.2)),
            0.7,
        );
        assert_eq!(box_distance(&big, &small), 0.0);
        assert!((overlap_volume(&big, &small) - 0.03).abs() < 1e-12);
        assert!((overlap_volume(&small, &big) - 0.03).abs() < 1e-12);
        let cp = closest_points(&big, &small);
        assert!((cp.on_a - small.center).norm() < 1e-12);
        // Half-overlapping unit cubes: volume 1/2, centroid halfway, penetration 1/2.
        let a = cube([0.0, 0.0, 0.0], 1.0);
        let b = cube([0.5, 0.0, 0.0], 1.0);
        let i = box_intersection(&a, &b).unwrap();
        assert!((i.volume - 0.5).abs() < 1e-12);
        assert!((i.centroid - Vec3::new(0.25, 0.0, 0.0)).norm() < 1e-12);
        assert!((signed_distance(&a, &b) + 0.5).abs() < 1e-12);
        // Pushing `small` out through the top face (z = 1) is shortest: 1 - (0.3 - 0.1).
        assert!((penetration_depth(&big, &small) - 0.8).abs() < 1e-12);
        // A side-2 cube and itself turned 45 degrees about z meet in a regular octagonal
        // prism: octagon area 8 (sqrt 2 - 1) for inradius 1, height 2.
        let r = rotated_z(big, FRAC_PI_4);
        let want = 16.0 * (SQRT_2 - 1.0);
        assert!((overlap_volume(&big, &r) - want).abs() < 1e-12);
        assert!((overlap_volume(&big, &big) - 8.0).abs() < 1e-12);
    }

    #[test]
    fn distances_match_brute_force() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let mut separated = 0;
        for _ in 0..400 {
            let (a, b) = (random_box(&mut rng), random_box(&mut rng));
            let d = box_distance(&a, &b);
            let cp = closest_points(&a, &b);
            assert!((cp.distance - d).abs() < 1e-12);
            assert!(a.contains(&cp.on_a, 1e-9) && b.contains(&cp.on_b, 1e-9));
            assert_eq!(boxes_intersect(&a, &b), d == 0.0);
            if d > 0.0 {
                separated += 1;
                let want = brute_distance(&a, &b);
                assert!((d - want).abs() < 1e-9, "{d} vs {want}");
                assert_eq!(overlap_volume(&a, &b), 0.0);
            }
        }
        assert!(separated > 120, "{separated}");
    }

    #[test]
    fn touching_pairs_counts_what_boxes_touch_says_pair_by_pair() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        for (n, tol) in [(0, 0.1), (1, 0.1), (12, 0.0), (40, 0.05), (40, 0.3)] {
            let boxes: Vec<Obb> = (0..n).map(|_| random_box(&mut rng)).collect();
            let want = (0..n)
                .flat_map(|i| (i + 1..n).map(move |j| (i, j)))
                .filter(|&(i, j)| boxes_touch(&boxes[i], &boxes[j], tol))
                .count();
            assert_eq!(touching_pairs(&boxes, tol), want, "{n} boxes, tolerance {tol}");
            if n == 40 {
                assert!(want > 20 && want < n * (n - 1) / 2, "{want}");
            }
        }
    }

    #[test]
    fn overlap_volume_matches_sampling() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let mut checked = 0;
        while checked < 5 {
            let a = random_box(&mut rng);
            let b = random_box(&mut rng);
            let v = overlap_volume(&a, &b);
            assert!((v - overlap_volume(&b, &a)).abs() < 1e-9);
            assert!(v <= a.volume().min(b.volume()) + 1e-12);
            if v < 0.05 * a.volume() {
                continue;
            }
            checked += 1;
            // Uniform samples in `a`: the fraction inside `b` estimates v / vol(a).
            let n = 20000;
            let inside = (0..n)
                .filter(|_| {
                    let l = Vec3::from_fn(|k, _| rng.random_range(-0.5..0.5) * a.lengths[k]);
                    b.contains(&a.to_world(&l), 0.0)
                })
                .count();
            let est = inside as f64 / n as f64 * a.volume();
            let sigma = a.volume() * (0.25 / n as f64).sqrt();
            assert!((est - v).abs() < 5.0 * sigma, "{est} vs {v}");
        }
    }

    #[test]
    fn contact_graph_edges_and_components() {
        let boxes = vec![
            cube([0.0, 0.0, 0.0], 1.0),
            cube([1.0, 0.0, 0.0], 1.0),  // touches 0
            cube([2.05, 0.0, 0.0], 1.0), // 0.05 from 1
            cube([6.0, 0.0, 0.0], 1.0),  // far away
        ];
        let diag = shape_diagonal(&boxes);
        assert!((diag - 51f64.sqrt()).abs() < 1e-12);
        let g = ContactGraph::build_abs(&boxes, 0.1);
        assert_eq!(
            g.edges.iter().map(|e| (e.a, e.b)).collect::<Vec<_>>(),
            vec![(0, 1), (1, 2)]
        );
        assert!((g.edges[1].distance - 0.05).abs() < 1e-12);
        assert_eq!(g.neighbors(1), vec![0, 2]);
        assert_eq!(g.components(), vec![vec![0, 1, 2], vec![3]]);
        assert!(!g.is_connected());
        let tight = ContactGraph::build_abs(&boxes, 0.01);
        assert_eq!(tight.edges.len(), 1);
        let loose = ContactGraph::build(&boxes, 0.5);
        assert!(loose.is_connected());
    }
}
