//! Tight oriented bounding boxes of point sets and meshes.
//!
//! The fit searches box orientations in three stages:
//! 1. candidate "up" axes: the normals of the convex hull's faces (largest faces first) and the
//!    principal axes (PCA) of the points and of the hull surface;
//! 2. for each axis, the points are projected onto the plane across it and the minimum-area
//!    rectangle of their 2D hull is found by rotating calipers (exact for that axis);
//! 3. the best frame is refined by a local search over small rotations (coordinate descent
//!    with shrinking angles), which finds boxes that touch the hull only along edges.
//!
//! The extents are finally measured on *all* input points, so the box always contains them.
//! Degenerate inputs (a single point, points on a line or in a plane) give a box whose thin sides
//! are [`min_thickness`] thick: `MIN_THICKNESS_REL` of the points' diagonal, at least
//! `MIN_THICKNESS_ABS`. The frame is returned right-handed and, among the 24 equivalent
//! orderings/signs of its axes, the one closest to the world axes (so axis-aligned parts get
//! identity axes).

use super::mesh::Mesh;
use super::obb::{Obb, Vec3};
use crate::error::{Error, Result};
use nalgebra::{Matrix3, Rotation3, SymmetricEigen, Unit};
use parry3d_f64::math::Vector3 as PVec3;
use parry3d_f64::transformation::try_convex_hull;
use std::collections::HashMap;

/// Thinnest side of a fitted box, relative to the diagonal of the points' bounds.
pub const MIN_THICKNESS_REL: f64 = 1e-4;
/// Thinnest side of a fitted box in absolute units (used when all points coincide).
pub const MIN_THICKNESS_ABS: f64 = 1e-6;
/// At most this many distinct hull-face normals are tried as box axes (largest faces first).
const MAX_FACE_AXES: usize = 96;

/// Thickness given to the thin sides of a box around points whose bounds have diagonal `diag`.
pub fn min_thickness(diag: f64) -> f64 {
    (MIN_THICKNESS_REL * diag).max(MIN_THICKNESS_ABS)
}

/// The tightest box this module finds around the vertices used by the mesh's triangles
/// (all vertices when it has none). Errors when the mesh has no vertices or a non-finite one.
pub fn fit_mesh(mesh: &Mesh) -> Result<Obb> {
    if mesh.triangles.is_empty() {
        return fit_points(&mesh.positions);
    }
    let n = mesh.positions.len();
    let mut used = vec![false; n];
    for t in &mesh.triangles {
        for &v in t {
            let slot = used.get_mut(v as usize).ok_or_else(|| {
                Error::invalid("mesh", format!("vertex index {v} out of range ({n} vertices)"))
            })?;
            *slot = true;
        }
    }
    let points: Vec<Vec3> = mesh
        .positions
        .iter()
        .zip(&used)
        .filter(|(_, &u)| u)
        .map(|(p, _)| *p)
        .collect();
    fit_points(&points)
}

/// The tightest box this module finds around `points` (see the module docs).
pub fn fit_points(points: &[Vec3]) -> Result<Obb> {
    let (lo, hi) = checked_bounds(points)?;
    let floor = min_thickness((hi - lo).norm());
    if (hi - lo).norm() <= MIN_THICKNESS_ABS {
        // All points (nearly) coincide: no orientation is better than another.
        return Ok(measured(points, &Matrix3::identity(), floor));
    }
    let unique = dedup(points);
    let mut axes: Vec<Vec3> = Vec::new();
    let hull = hull_of(&unique);
    let work: &[Vec3] = match &hull {
        Some((verts, tris)) => {
            axes.extend(face_axes(verts, tris));
            axes.extend(
                pca_frame(&surface_covariance(verts, tris))
                    .column_iter()
                    .map(|c| c.into_owned()),
            );
            verts
        }
        None => &unique,
    };
    let pca = pca_frame(&point_covariance(points));
    axes.extend(pca.column_iter().map(|c| c.into_owned()));
    // World axes: parts modelled axis-aligned get exactly that box, and the fit never loses to
    // the axis-aligned bounds.
    axes.extend([Vec3::x(), Vec3::y(), Vec3::z()]);

    let mut best = (objective(work, &pca, floor), pca);
    for n in &axes {
        if let Some(frame) = best_frame_about(work, n) {
            let v = objective(work, &frame, floor);
            if v < best.0 {
                best = (v, frame);
            }
        }
    }
    let mut frame = refine(work, best.1, best.0, floor);
    // The search objective differs slightly from the true volume; never end worse than the PCA
    // box or the axis-aligned bounds.
    for fallback in [pca, Matrix3::identity()] {
        if volume_of(work, &fallback, floor) < volume_of(work, &frame, floor) {
            frame = fallback;
        }
    }
    Ok(measured(points, &frame, floor))
}

/// The box with the principal axes of the points' covariance (the classic PCA box): the
/// starting point the fit improves on, exposed for comparison.
pub fn pca_obb(points: &[Vec3]) -> Result<Obb> {
    let (lo, hi) = checked_bounds(points)?;
    let floor = min_thickness((hi - lo).norm());
    Ok(measured(points, &pca_frame(&point_covariance(points)), floor))
}

/// Bounds of finite points; errors on an empty set or a NaN/infinite coordinate.
fn checked_bounds(points: &[Vec3]) -> Result<(Vec3, Vec3)> {
    if let Some(i) = points.iter().position(|p| p.iter().any(|x| !x.is_finite())) {
        return Err(Error::invalid(
            format!("point {i}"),
            "coordinate is NaN or infinite; cannot fit a box",
        ));
    }
    let first = *points
        .first()
        .ok_or_else(|| Error::invalid("box fit", "no points to fit a box to"))?;
    Ok(points
        .iter()
        .fold((first, first), |(lo, hi), p| (lo.inf(p), hi.sup(p))))
}

/// Removes exactly repeated points (the hull wants distinct ones).
fn dedup(points: &[Vec3]) -> Vec<Vec3> {
    let mut v: Vec<Vec3> = points.to_vec();
    v.sort_by(|a, b| {
        a.x.total_cmp(&b.x)
            .then(a.y.total_cmp(&b.y))
            .then(a.z.total_cmp(&b.z))
    });
    v.dedup();
    v
}

/// Convex hull vertices and triangles, or `None` when the points are (nearly) flat or the hull
/// algorithm gives up; the caller then works on all points.
fn hull_of(points: &[Vec3]) -> Option<(Vec<Vec3>, Vec<[u32; 3]>)> {
    if points.len() < 4 {
        return None;
    }
    let pts: Vec<PVec3> = points.iter().map(|p| PVec3::new(p.x, p.y, p.z)).collect();
    let (verts, tris) = try_convex_hull(&pts).ok()?;
    let verts: Vec<Vec3> = verts.iter().map(|p| Vec3::new(p.x, p.y, p.z)).collect();
    let valid = verts.len() >= 4
        && tris.len() >= 4
        && tris.iter().all(|t| t.iter().all(|&i| (i as usize) < verts.len()));
    valid.then_some((verts, tris))
}

/// Distinct unit normals of the hull's faces (up to sign), largest total face area first.
fn face_axes(verts: &[Vec3], tris: &[[u32; 3]]) -> Vec<Vec3> {
    let mut by_dir: HashMap<[i64; 3], (Vec3, f64)> = HashMap::new();
    for t in tris {
        let [a, b, c] = t.map(|i| verts[i as usize]);
        let n = (b - a).cross(&(c - a));
        let area = n.norm();
        if area <= 0.0 || !area.is_finite() {
            continue;
        }
        let mut n = n / area;
        // One sign per direction.
        let k = n.iamax();
        if n[k] < 0.0 {
            n = -n;
        }
        let key = [0, 1, 2].map(|i| (n[i] * 1e6).round() as i64);
        by_dir.entry(key).or_insert((n, 0.0)).1 += area;
    }
    let mut dirs: Vec<(Vec3, f64)> = by_dir.into_values().collect();
    dirs.sort_by(|a, b| {
        b.1.total_cmp(&a.1)
            .then(a.0.x.total_cmp(&b.0.x))
            .then(a.0.y.total_cmp(&b.0.y))
            .then(a.0.z.total_cmp(&b.0.z))
    });
    dirs.into_iter().take(MAX_FACE_AXES).map(|d| d.0).collect()
}

/// Covariance of points (each weighs the same).
fn point_covariance(points: &[Vec3]) -> Matrix3<f64> {
    let n = points.len() as f64;
    let mean = points.iter().sum::<Vec3>() / n;
    points
        .iter()
        .map(|p| {
            let d = p - mean;
            d * d.transpose()
        })
        .sum::<Matrix3<f64>>()
        / n
}

/// Covariance of the hull surface (uniform density over its area), so dense tessellation in
/// one spot does not pull the axes the way vertex covariance does.
fn surface_covariance(verts: &[Vec3], tris: &[[u32; 3]]) -> Matrix3<f64> {
    let mut area = 0.0;
    let mut first = Vec3::zeros();
    let mut second = Matrix3::zeros();
    for t in tris {
        let [a, b, c] = t.map(|i| verts[i as usize]);
        let w = (b - a).cross(&(c - a)).norm() * 0.5;
        let s = a + b + c;
        area += w;
        first += s * (w / 3.0);
        // Exact second moment of a triangle: (a aT + b bT + c cT + s sT) / 12 per unit area.
        second +=
            (a * a.transpose() + b * b.transpose() + c * c.transpose() + s * s.transpose()) * (w / 12.0);
    }
    if area <= 0.0 {
        return point_covariance(verts);
    }
    let mean = first / area;
    second / area - mean * mean.transpose()
}

/// Orthonormal right-handed frame (columns) of the covariance's eigenvectors.
fn pca_frame(cov: &Matrix3<f64>) -> Matrix3<f64> {
    let eig = SymmetricEigen::new(*cov);
    let e = eig.eigenvectors;
    orthonormal(e.column(0).into_owned(), e.column(1).into_owned()).unwrap_or_else(Matrix3::identity)
}

/// Right-handed orthonormal frame from two (roughly orthogonal) directions.
fn orthonormal(a: Vec3, b: Vec3) -> Option<Matrix3<f64>> {
    let a = a.try_normalize(1e-12)?;
    let b = (b - a * a.dot(&b)).try_normalize(1e-12)?;
    Some(Matrix3::from_columns(&[a, b, a.cross(&b)]))
}

/// Extents of the points along the frame's axes.
fn extents(points: &[Vec3], frame: &Matrix3<f64>) -> Vec3 {
    let mut lo = Vec3::repeat(f64::INFINITY);
    let mut hi = Vec3::repeat(f64::NEG_INFINITY);
    let rt = frame.transpose();
    for p in points {
        let l = rt * p;
        lo = lo.inf(&l);
        hi = hi.sup(&l);
    }
    hi - lo
}

/// Volume of the box with the frame's axes around `points`, thin sides raised to `floor`.
fn volume_of(points: &[Vec3], frame: &Matrix3<f64>, floor: f64) -> f64 {
    extents(points, frame).map(|e| e.max(floor)).product()
}

/// What the search minimises: the volume with every side grown by `floor`. Unlike the floored
/// volume it still grows when a thin side widens, so flat or linear inputs keep their axes on the
/// points instead of drifting within the thickness floor.
fn objective(points: &[Vec3], frame: &Matrix3<f64>, floor: f64) -> f64 {
    extents(points, frame).map(|e| e + floor).product()
}

/// The frame with third axis `n` whose box is smallest: the minimum-area rectangle of the points
/// projected across `n`.
fn best_frame_about(points: &[Vec3], n: &Vec3) -> Option<Matrix3<f64>> {
    let n = n.try_normalize(1e-12)?;
    let helper = if n.x.abs() < 0.9 { Vec3::x() } else { Vec3::y() };
    let u = n.cross(&helper).normalize();
    let v = n.cross(&u);
    let flat: Vec<[f64; 2]> = points.iter().map(|p| [p.dot(&u), p.dot(&v)]).collect();
    let hull = hull_2d(flat);
    let dir = min_area_direction(&hull)?;
    let a = u * dir[0] + v * dir[1];
    orthonormal(a, n.cross(&a))
}

/// Convex hull of 2D points, counter-clockwise, without collinear points (monotone chain).
pub(crate) fn hull_2d(mut pts: Vec<[f64; 2]>) -> Vec<[f64; 2]> {
    pts.sort_by(|a, b| a[0].total_cmp(&b[0]).then(a[1].total_cmp(&b[1])));
    pts.dedup();
    if pts.len() < 3 {
        return pts;
    }
    let cross =
        |o: [f64; 2], a: [f64; 2], b: [f64; 2]| (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0]);
    let mut h: Vec<[f64; 2]> = Vec::with_capacity(2 * pts.len());
    for pass in 0..2 {
        let start = h.len();
        let iter: Box<dyn Iterator<Item = &[f64; 2]>> = if pass == 0 {
            Box::new(pts.iter())
        } else {
            Box::new(pts.iter().rev())
        };
        for &p in iter {
            while h.len() >= start + 2 && cross(h[h.len() - 2], h[h.len() - 1], p) <= 0.0 {
                h.pop();
            }
            h.push(p);
        }
        h.pop();
    }
    h
}

/// Unit direction of one side of the minimum-area rectangle around a convex CCW polygon
/// (rotating calipers: one rectangle side lies on a polygon edge). `None` for an empty polygon.
pub(crate) fn min_area_direction(poly: &[[f64; 2]]) -> Option<[f64; 2]> {
    let n = poly.len();
    match n {
        0 => return None,
        1 => return Some([1.0, 0.0]),
        2 => {
            let d = [poly[1][0] - poly[0][0], poly[1][1] - poly[0][1]];
            let l = d[0].hypot(d[1]);
            return Some(if l > 0.0 { [d[0] / l, d[1] / l] } else { [1.0, 0.0] });
        }
        _ => {}
    }
    let dot = |p: [f64; 2], d: [f64; 2]| p[0] * d[0] + p[1] * d[1];
    let at = |i: usize| poly[i % n];
    let argmax =
        |f: &dyn Fn([f64; 2]) -> f64| (0..n).fold(0, |b, i| if f(poly[i]) > f(poly[b]) { i } else { b });
    // Calipers: j is the farthest vertex along the edge direction, m against it, k across it
    // (along the inward normal). Each only moves forward as the edges turn counter-clockwise.
    let (mut j, mut k, mut m) = (0usize, 0usize, 0usize);
    let mut best: Option<(f64, [f64; 2])> = None;
    let mut started = false;
    for i in 0..n {
        let (p, q) = (at(i), at(i + 1));
        let (dx, dy) = (q[0] - p[0], q[1] - p[1]);
        let len = dx.hypot(dy);
        if len <= 0.0 {
            continue;
        }
        let d = [dx / len, dy / len];
        let nrm = [-d[1], d[0]];
        if !started {
            j = argmax(&|x| dot(x, d));
            k = argmax(&|x| dot(x, nrm));
            m = argmax(&|x| -dot(x, d));
            started = true;
        }
        let climb = |mut idx: usize, f: &dyn Fn([f64; 2]) -> f64| {
            for _ in 0..n {
                if f(at(idx + 1)) > f(at(idx)) {
                    idx += 1;
                } else {
                    break;
                }
            }
            idx % n
        };
        j = climb(j, &|x| dot(x, d));
        k = climb(k, &|x| dot(x, nrm));
        m = climb(m, &|x| -dot(x, d));
        let width = dot(at(j), d) - dot(at(m), d);
        let height = dot(at(k), nrm) - dot(p, nrm);
        let area = width * height;
        if best.is_none_or(|(a, _)| area < a) {
            best = Some((area, d));
        }
    }
    best.map(|b| b.1)
}

/// Coordinate descent over small rotations of the frame about its own axes.
fn refine(points: &[Vec3], mut frame: Matrix3<f64>, mut vol: f64, floor: f64) -> Matrix3<f64> {
    let mut angle = 0.05;
    while angle > 1e-5 {
        let mut improved = false;
        for k in 0..3 {
            for s in [1.0, -1.0] {
                let axis = Unit::new_normalize(frame.column(k).into_owned());
                let r = Rotation3::from_axis_angle(&axis, s * angle);
                let cand = r.matrix() * frame;
                let v = objective(points, &cand, floor);
                if v < vol * (1.0 - 1e-12) {
                    frame = cand;
                    vol = v;
                    improved = true;
                }
            }
        }
        if !improved {
            angle *= 0.5;
        }
    }
    orthonormal(frame.column(0).into_owned(), frame.column(1).into_owned()).unwrap_or(frame)
}

/// The box with `frame`'s axes (reordered to the canonical frame) measured on all points.
fn measured(points: &[Vec3], frame: &Matrix3<f64>, floor: f64) -> Obb {
    let frame = canonical(frame);
    let rt = frame.transpose();
    let mut lo = Vec3::repeat(f64::INFINITY);
    let mut hi = Vec3::repeat(f64::NEG_INFINITY);
    for p in points {
        let l = rt * p;
        lo = lo.inf(&l);
        hi = hi.sup(&l);
    }
    let lengths = (hi - lo).map(|e| e.max(floor));
    let center = frame * ((lo + hi) * 0.5);
    Obb::from_frame(
        center,
        lengths,
        frame.column(0).into_owned(),
        frame.column(1).into_owned(),
    )
}

/// Of the 24 right-handed frames made by permuting and negating the axes, the one closest to the
/// world axes (largest trace). Makes fitted boxes independent of search order.
fn canonical(frame: &Matrix3<f64>) -> Matrix3<f64> {
    const PERMS: [[usize; 3]; 6] = [[0, 1, 2], [0, 2, 1], [1, 0, 2], [1, 2, 0], [2, 0, 1], [2, 1, 0]];
    let cols: [Vec3; 3] = std::array::from_fn(|i| frame.column(i).into_owned());
    let mut best: Option<(f64, Matrix3<f64>)> = None;
    for p in PERMS {
        for signs in 0..4u32 {
            let s0 = if signs & 1 == 0 { 1.0 } else { -1.0 };
            let s1 = if signs & 2 == 0 { 1.0 } else { -1.0 };
            let a = cols[p[0]] * s0;
            let b = cols[p[1]] * s1;
            let c = a.cross(&b);
            let score = a.x + b.y + c.z;
            if best.as_ref().is_none_or(|(s, _)| score > *s + 1e-12) {
                best = Some((score, Matrix3::from_columns(&[a, b, c])));
            }
        }
    }
    best.map(|b| b.1).unwrap_or(*frame)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn rotated_box(seed: u64) -> Obb {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let r = Rotation3::from_euler_angles(
            rng.random_range(-3.0..3.0),
            rng.random_range(-1.5..1.5),
            rng.random_range(-3.0..3.0),
        );
        Obb::from_frame(
            Vec3::new(
                rng.random_range(-2.0..2.0),
                rng.random_range(-2.0..2.0),
                rng.random_range(-2.0..2.0),
            ),
            Vec3::new(
                rng.random_range(0.1..2.0),
                rng.random_range(0.1..2.0),
                rng.random_range(0.1..2.0),
            ),
            r * Vec3::x(),
            r * Vec3::y(),
        )
    }

    /// Same box up to axis order and signs.
    fn assert_same_box(a: &Obb, b: &Obb, tol: f64) {
        assert!((a.center - b.center).norm() < tol, "{a:?} vs {b:?}");
        for i in 0..3 {
            let matched = (0..3).any(|j| {
                (a.lengths[i] - b.lengths[j]).abs() < tol
                    && (a.axes[i].dot(&b.axes[j]).abs() - 1.0).abs() < tol
            });
            assert!(matched, "axis {i} of {a:?} not in {b:?}");
        }
    }

    fn right_handed(o: &Obb) -> bool {
        (o.axes[0].cross(&o.axes[1]) - o.axes[2]).norm() < 1e-9
            && o.axes.iter().all(|a| (a.norm() - 1.0).abs() < 1e-9)
    }

    #[test]
    fn corners_of_rotated_boxes_give_the_box_back() {
        for seed in 0..40 {
            let b = rotated_box(seed);
            let fit = fit_points(&b.corners()).unwrap();
            assert_same_box(&fit, &b, 1e-6);
            assert!(right_handed(&fit));
        }
        // A cube: PCA has no preferred axes; hull faces do.
        let r = Rotation3::from_euler_angles(0.4, 0.2, -0.7);
        let cube = Obb::from_frame(Vec3::zeros(), Vec3::repeat(1.0), r * Vec3::x(), r * Vec3::y());
        assert_same_box(&fit_points(&cube.corners()).unwrap(), &cube, 1e-6);
    }

    #[test]
    fn axis_aligned_input_gives_identity_axes() {
        let b = Obb::axis_aligned(Vec3::new(1.0, 2.0, 3.0), Vec3::new(0.2, 3.0, 1.0));
        let fit = fit_points(&b.corners()).unwrap();
        assert_eq!(fit.axes, [Vec3::x(), Vec3::y(), Vec3::z()]);
        assert!((fit.lengths - b.lengths).norm() < 1e-12);
    }

    #[test]
    fn random_points_are_contained_and_never_worse_than_pca() {
        for seed in 0..30 {
            let b = rotated_box(seed);
            let mut rng = ChaCha8Rng::seed_from_u64(seed + 100);
            let pts: Vec<Vec3> = (0..200)
                .map(|_| b.to_world(&Vec3::from_fn(|k, _| rng.random_range(-0.5..0.5) * b.lengths[k])))
                .collect();
            let fit = fit_points(&pts).unwrap();
            assert!(right_handed(&fit));
            for p in &pts {
                assert!(fit.contains(p, 1e-9), "{p} outside {fit:?}");
            }
            let pca = pca_obb(&pts).unwrap();
            assert!(fit.volume() <= pca.volume() * (1.0 + 1e-9));
            // Random interior points fill the box: the fit is close to the true box.
            assert!(fit.volume() <= b.volume() * 1.0 + 1e-12);
            assert!(
                fit.volume() >= b.volume() * 0.7,
                "{} vs {}",
                fit.volume(),
                b.volume()
            );
        }
    }

    #[test]
    fn beats_pca_on_a_skewed_cloud() {
        // A thin rectangle with many points near one corner pulls PCA off the rectangle's axes.
        let mut pts = vec![
            Vec3::new(0.0, 0.0, 0.0),
            Vec3::new(4.0, 0.0, 0.0),
            Vec3::new(4.0, 1.0, 0.0),
            Vec3::new(0.0, 1.0, 0.0),
        ];
        for i in 0..50 {
            pts.push(Vec3::new(3.9 + 0.001 * i as f64, 0.95, 0.0));
        }
        let top: Vec<Vec3> = pts.iter().map(|p| p + Vec3::new(0.0, 0.0, 0.5)).collect();
        pts.extend(top);
        let fit = fit_points(&pts).unwrap();
        let pca = pca_obb(&pts).unwrap();
        assert!((fit.volume() - 2.0).abs() < 1e-9, "{}", fit.volume());
        assert!(pca.volume() > fit.volume() * 1.05, "{}", pca.volume());
    }

    #[test]
    fn degenerate_inputs() {
        assert!(fit_points(&[]).is_err());
        assert!(fit_points(&[Vec3::new(f64::NAN, 0.0, 0.0)])
            .unwrap_err()
            .to_string()
            .contains("point 0"));
        let one = fit_points(&[Vec3::new(1.0, 2.0, 3.0)]).unwrap();
        assert_eq!(one.center, Vec3::new(1.0, 2.0, 3.0));
        assert_eq!(one.lengths, Vec3::repeat(MIN_THICKNESS_ABS));
        // A segment: long side along it, two thin sides.
        let dir = Vec3::new(1.0, 2.0, 2.0) / 3.0;
        let line: Vec<Vec3> = (0..10).map(|i| dir * (i as f64)).collect();
        let fit = fit_points(&line).unwrap();
        let mut l: Vec<f64> = fit.lengths.iter().copied().collect();
        l.sort_by(f64::total_cmp);
        assert!((l[2] - 9.0).abs() < 1e-9);
        assert!((l[0] - 9e-4).abs() < 1e-9 && (l[1] - 9e-4).abs() < 1e-9, "{l:?}");
        // A tilted flat rectangle: exact rectangle, thin third side.
        let r = Rotation3::from_euler_angles(0.3, 0.9, -0.2);
        let mut flat = vec![];
        for (x, y) in [
            (0.0, 0.0),
            (2.0, 0.0),
            (2.0, 1.0),
            (0.0, 1.0),
            (1.0, 0.5),
            (0.3, 0.7),
        ] {
            flat.push(r * Vec3::new(x, y, 0.0));
        }
        let fit = fit_points(&flat).unwrap();
        assert!(right_handed(&fit));
        let mut l: Vec<f64> = fit.lengths.iter().copied().collect();
        l.sort_by(f64::total_cmp);
        let (lo, hi) = checked_bounds(&flat).unwrap();
        let thin = min_thickness((hi - lo).norm());
        assert!(thin > 1e-4 && thin < 1e-3);
        assert!((l[0] - thin).abs() < 1e-12, "{l:?}");
        assert!((l[1] - 1.0).abs() < 1e-9 && (l[2] - 2.0).abs() < 1e-9, "{l:?}");
        for p in &flat {
            assert!(fit.contains(p, 1e-9));
        }
    }

    #[test]
    fn mesh_fit_ignores_unused_vertices() {
        let b = rotated_box(3);
        let mut positions = b.corners().to_vec();
        positions.push(Vec3::new(100.0, 100.0, 100.0));
        let tris = vec![[0, 1, 3], [4, 5, 6], [7, 2, 1]];
        let mesh = Mesh::new(positions, tris).unwrap();
        assert_same_box(&fit_mesh(&mesh).unwrap(), &b, 1e-6);
    }

    fn brute_min_area(poly: &[[f64; 2]]) -> f64 {
        let n = poly.len();
        (0..n)
            .map(|i| {
                let (p, q) = (poly[i], poly[(i + 1) % n]);
                let l = (q[0] - p[0]).hypot(q[1] - p[1]);
                let d = [(q[0] - p[0]) / l, (q[1] - p[1]) / l];
                area_along(poly, d)
            })
            .fold(f64::INFINITY, f64::min)
    }

    fn area_along(pts: &[[f64; 2]], d: [f64; 2]) -> f64 {
        let (mut a0, mut a1, mut b0, mut b1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
        for p in pts {
            let a = p[0] * d[0] + p[1] * d[1];
            let b = -p[0] * d[1] + p[1] * d[0];
            a0 = a0.min(a);
            a1 = a1.max(a);
            b0 = b0.min(b);
            b1 = b1.max(b);
        }
        (a1 - a0) * (b1 - b0)
    }

    proptest! {
        #[test]
        fn calipers_match_brute_force(pts in proptest::collection::vec((-10.0..10.0f64, -10.0..10.0f64), 3..40)) {
            let pts: Vec<[f64; 2]> = pts.into_iter().map(|(x, y)| [x, y]).collect();
            let hull = hull_2d(pts.clone());
            prop_assume!(hull.len() >= 3);
            let d = min_area_direction(&hull).unwrap();
            let got = area_along(&pts, d);
            let want = brute_min_area(&hull);
            prop_assert!((got - want).abs() <= 1e-9 * want.max(1.0), "{} vs {}", got, want);
        }

        #[test]
        fn nearly_flat_or_straight_inputs_fit(
            pts in proptest::collection::vec((-1.0..1.0f64, -1.0..1.0f64, -1.0..1.0f64), 4..40),
            noise in prop_oneof![Just(0.0), Just(1e-13), Just(1e-9), Just(1e-6)],
            line in any::<bool>(),
        ) {
            // Squash the cloud onto a tilted plane (or line) plus a little noise.
            let r = Rotation3::from_euler_angles(0.7, -0.4, 1.9);
            let pts: Vec<Vec3> = pts
                .into_iter()
                .map(|(x, y, z)| r * Vec3::new(x, if line { y * noise } else { y }, z * noise))
                .collect();
            let fit = fit_points(&pts).unwrap();
            prop_assert!(right_handed(&fit));
            prop_assert!(fit.lengths.iter().all(|&l| l >= MIN_THICKNESS_ABS));
            for p in &pts {
                prop_assert!(fit.contains(p, 1e-12));
            }
        }

        #[test]
        fn fit_never_panics_and_contains(pts in proptest::collection::vec((-3i32..3, -3i32..3, -3i32..3), 1..30), scale in 1e-3..1e3f64) {
            // Integer grids make many coplanar / collinear / repeated points.
            let pts: Vec<Vec3> = pts.into_iter().map(|(x, y, z)| Vec3::new(x as f64, y as f64, z as f64) * scale).collect();
            let fit = fit_points(&pts).unwrap();
            prop_assert!(right_handed(&fit));
            for p in &pts {
                prop_assert!(fit.contains(p, 1e-9 * scale));
            }
            prop_assert!(fit.volume() <= pca_obb(&pts).unwrap().volume() * (1.0 + 1e-9));
        }
    }
}
