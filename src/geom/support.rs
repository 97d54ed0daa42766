//! Physical support: whether a shape of solid boxes (y up) stands on the ground, its centre of
//! mass over the convex hull of the corners that touch the ground.

use super::{Obb, Vec3};
use nalgebra::Vector2;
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
    /// Whether the centre of mass lies strictly inside the support polygon (`margin > 0`).
    pub stands: bool,
    /// Signed distance of the centre of mass (projected) to the support polygon's edge,
    /// relative to the shape diagonal: positive inside.
    pub margin: f64,
    /// Number of box corners counted as touching the ground.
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
