//! Plausibility measures that do not come from the model: a shape should stand, be symmetric,
//! be connected and not interpenetrate. (Connectivity and interpenetration use the contact
//! queries in `geom::contact`.)

use crate::geom::{Obb, Vec3};
use nalgebra::Matrix3;

pub use crate::geom::support::{convex_hull_2d, signed_distance_to_polygon, support, support_with, Support};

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
    use nalgebra::Vector2;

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
