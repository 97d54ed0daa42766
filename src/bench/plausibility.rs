//! Plausibility measures that do not come from the model: a shape should stand, be symmetric,
//! be connected and not interpenetrate. (Connectivity and interpenetration use the contact
//! queries in `geom::contact`.)

use crate::geom::{Obb, Vec3};
use nalgebra::{Matrix3, Vector2};
use serde::Serialize;

/// Convex hull of 2D points (Andrew's monotone chain), counter-clockwise, no repeated points.
/// Hand-written: 20 lines, and no 2D geometry crate is otherwise needed.
pub fn convex_hull_2d(points: &[Vector2<f64>]) -> Vec<Vector2<f64>> {
    let mut p: Vec<Vector2<f64>> = points.to_vec();
    p.sort_by(|a, b| a.x.total_cmp(&b.x).then(a.y.total_cmp(&b.y)));
    p.dedup_by(|a, b| (*a - *b).norm() < 1e-12);
    if p.len() < 3 {
        return p;
    }
    let cross = |o: &Vector2<f64>, a: &Vector2<f64>, b: &Vector2<f64>| (a - o).perp(&(b - o));
    let mut hull: Vec<Vector2<f64>> = Vec::with_capacity(2 * p.len());
    for pass in 0..2 {
        let start = hull.len();
        let iter: Box<dyn Iterator<Item = &Vector2<f64>>> = if pass == 0 {
            Box::new(p.iter())
        } else {
            Box::new(p.iter().rev())
        };
        for q in iter {
            while hull.len() >= start + 2 && cross(&hull[hull.len() - 2], &hull[hull.len() - 1], q) <= 0.0 {
                hull.pop();
            }
            hull.push(*q);
        }
        hull.pop();
    }
    hull
}

/// Signed distance from `q` to the boundary of a counter-clockwise convex polygon: positive
/// inside. Degenerate polygons (a point or a segment) give minus the distance to them.
pub fn signed_distance_to_polygon(q: &Vector2<f64>, poly: &[Vector2<f64>]) -> f64 {
    let seg_dist = |a: &Vector2<f64>, b: &Vector2<f64>| {
        let ab = b - a;
        let t = if ab.norm_squared() > 0.0 {
            ((q - a).dot(&ab) / ab.norm_squared()).clamp(0.0, 1.0)
        } else {
            0.0
        };
        (q - (a + ab * t)).norm()
    };
    match poly.len() {
        0 => f64::NEG_INFINITY,
        1 => -(q - poly[0]).norm(),
        2 => -seg_dist(&poly[0], &poly[1]),
        n => {
            let mut inside = true;
            let mut d = f64::INFINITY;
            for i in 0..n {
                let (a, b) = (poly[i], poly[(i + 1) % n]);
                if (b - a).perp(&(q - a)) < 0.0 {
                    inside = false;
                }
                d = d.min(seg_dist(&a, &b));
            }
            if inside {
                d
            } else {
                -d
            }
        }
    }
}

/// Whether a shape of solid boxes stands on the ground (y up): its centre of mass lies over the
/// convex hull of the corners touching the ground.
#[derive(Debug, Clone, Serialize)]
pub struct Support {
    pub stands: bool,
    /// Signed distance of the centre of mass (projected) to the support polygon's edge,
    /// relative to the shape diagonal: positive inside.
    pub margin: f64,
    pub contact_points: usize,
}

/// [`support_with`] with corners within 1% of the diagonal of the lowest point on the ground.
pub fn support(boxes: &[Obb]) -> Support {
    support_with(boxes, 0.01)
}

/// Support with corners within `ground_tolerance` (relative to the diagonal) of the lowest
/// point counted as touching the ground. Real part boxes end at slightly different heights (a
/// chair's rear legs a little longer than its front legs), so an exact test would stand such a
/// chair on two legs; a tolerance of a few percent treats it as resting on all of them, as it
/// would after settling.
pub fn support_with(boxes: &[Obb], ground_tolerance: f64) -> Support {
    let corners: Vec<Vec3> = boxes.iter().flat_map(|b| b.corners()).collect();
    let (lo, hi) = crate::geom::obb::bounds_of(boxes).unwrap_or((Vec3::zeros(), Vec3::zeros()));
    let diag = (hi - lo).norm().max(1e-12);
    let ground = lo.y;
    let touching: Vec<Vector2<f64>> = corners
        .iter()
        .filter(|c| c.y <= ground + ground_tolerance * diag)
        .map(|c| Vector2::new(c.x, c.z))
        .collect();
    let mass: f64 = boxes.iter().map(|b| b.volume()).sum();
    let com = boxes.iter().map(|b| b.center * b.volume()).sum::<Vec3>() / mass.max(1e-300);
    let hull = convex_hull_2d(&touching);
    let margin = signed_distance_to_polygon(&Vector2::new(com.x, com.z), &hull) / diag;
    Support {
        stands: margin > 0.0,
        margin,
        contact_points: touching.len(),
    }
}

/// Bilateral symmetry error: mirror every box across the vertical plane through the shape's
/// centre (normal x, or z when that fits better) and measure how far the mirror image is from
/// the nearest box, averaged and relative to the diagonal. 0 = perfectly symmetric.
pub fn bilateral_symmetry_error(boxes: &[Obb]) -> f64 {
    let Some((lo, hi)) = crate::geom::obb::bounds_of(boxes) else {
        return 0.0;
    };
    let diag = (hi - lo).norm().max(1e-12);
    let centre = (lo + hi) * 0.5;
    let error_for = |normal: Vec3| {
        let h = Matrix3::identity() - normal * normal.transpose() * 2.0;
        let offset = centre - h * centre;
        boxes
            .iter()
            .map(|b| {
                let m = b.transformed(&h, &offset);
                boxes
                    .iter()
                    .map(|o| m.corner_distance(o))
                    .fold(f64::INFINITY, f64::min)
            })
            .sum::<f64>()
            / boxes.len() as f64
            / diag
    };
    error_for(Vec3::x()).min(error_for(Vec3::z()))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn table(leg_x: f64) -> Vec<Obb> {
        let mut v = vec![Obb::axis_aligned(
            Vec3::new(0.0, 1.0, 0.0),
            Vec3::new(2.0, 0.1, 1.0),
        )];
        for (x, z) in [(-leg_x, -0.4), (leg_x, -0.4), (-leg_x, 0.4), (leg_x, 0.4)] {
            v.push(Obb::axis_aligned(Vec3::new(x, 0.5, z), Vec3::new(0.1, 0.9, 0.1)));
        }
        v
    }

    #[test]
    fn hull_and_polygon_distance() {
        let pts: Vec<Vector2<f64>> = [
            (0.0, 0.0),
            (1.0, 0.0),
            (1.0, 1.0),
            (0.0, 1.0),
            (0.5, 0.5),
            (0.2, 0.1),
        ]
        .iter()
        .map(|&(x, y)| Vector2::new(x, y))
        .collect();
        let h = convex_hull_2d(&pts);
        assert_eq!(h.len(), 4);
        assert!((signed_distance_to_polygon(&Vector2::new(0.5, 0.5), &h) - 0.5).abs() < 1e-12);
        assert!((signed_distance_to_polygon(&Vector2::new(2.0, 0.5), &h) + 1.0).abs() < 1e-12);
    }

    #[test]
    fn a_table_stands_and_a_lopsided_one_does_not() {
        let t = table(0.9);
        let s = support(&t);
        assert!(s.stands && s.margin > 0.1, "{s:?}");
        assert_eq!(s.contact_points, 16);
        // All legs under one end: the top's mass hangs over the edge.
        let mut lop = t.clone();
        for b in &mut lop[1..] {
            b.center.x = 0.95 + (b.center.x.signum() * 0.02);
        }
        lop[0].lengths.x = 4.0;
        assert!(!support(&lop).stands);
    }

    #[test]
    fn symmetry_error_detects_asymmetry() {
        let t = table(0.9);
        assert!(bilateral_symmetry_error(&t) < 1e-9);
        let mut bent = t.clone();
        bent[1].center.x += 0.3;
        assert!(bilateral_symmetry_error(&bent) > 0.02);
    }
}
