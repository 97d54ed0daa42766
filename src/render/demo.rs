//! A synthetic armchair for pictures, documentation and tests: seat, tilted back, four legs made
//! by two nested reflections, and two arms (rest + support) made by one reflection.

use crate::geom::{Obb, Symmetry, Vec3};
use crate::structure::{Hierarchy, Node, Part, Provenance, Shape};
use nalgebra::Rotation3;

/// The sample chair: 5 parts, 10 placed boxes; y up, facing +x like the GRASS chairs.
/// Seat and legs come from shape `chair-a`, the back from `chair-b`, the arms from nowhere
/// (as if synthesized), so provenance colouring has something to show.
pub fn sample_chair() -> Shape {
    let part = |obb: Obb, label: &str, source: Option<(&str, usize)>| Part {
        obb,
        label: Some(label.into()),
        mesh: None,
        provenance: source.map(|(s, p)| Provenance {
            shape: s.into(),
            part: p,
        }),
    };
    let aa = |c: [f64; 3], l: [f64; 3]| Obb::axis_aligned(Vec3::from(c), Vec3::from(l));
    // The back leans back by 8 degrees (its up axis tilts toward -x).
    let tilt = Rotation3::from_axis_angle(&Vec3::z_axis(), 8f64.to_radians());
    let back = Obb::from_frame(
        Vec3::new(-0.27, 0.80, 0.0),
        Vec3::new(0.05, 0.66, 0.5),
        tilt * Vec3::x(),
        tilt * Vec3::y(),
    );
    let parts = vec![
        part(
            aa([0.0, 0.45, 0.0], [0.5, 0.06, 0.5]),
            "seat",
            Some(("chair-a", 0)),
        ),
        part(back, "back", Some(("chair-b", 1))),
        part(
            aa([0.2, 0.21, 0.2], [0.05, 0.42, 0.05]),
            "leg",
            Some(("chair-a", 2)),
        ),
        part(aa([0.0, 0.69, 0.27], [0.46, 0.04, 0.06]), "arm", None),
        part(aa([0.19, 0.575, 0.27], [0.04, 0.19, 0.04]), "arm support", None),
    ];
    let reflect = |normal: Vec3| Symmetry::Reflect {
        normal,
        point: Vec3::zeros(),
    };
    let hierarchy = Hierarchy {
        root: 11,
        nodes: vec![
            Node::Leaf { part: 2 },
            Node::Sym {
                child: 0,
                symmetry: reflect(Vec3::x()),
                copies: vec![],
            },
            Node::Sym {
                child: 1,
                symmetry: reflect(Vec3::z()),
                copies: vec![],
            },
            Node::Leaf { part: 0 },
            Node::Adj { left: 2, right: 3 },
            Node::Leaf { part: 1 },
            Node::Leaf { part: 3 },
            Node::Leaf { part: 4 },
            Node::Adj { left: 6, right: 7 },
            Node::Sym {
                child: 8,
                symmetry: reflect(Vec3::z()),
                copies: vec![],
            },
            Node::Adj { left: 5, right: 9 },
            Node::Adj { left: 4, right: 10 },
        ],
    };
    let mut shape = Shape::new("sample-chair", parts, Some(hierarchy));
    shape.category = Some("chair".into());
    shape
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sample_chair_is_valid() {
        let s = sample_chair();
        s.validate().unwrap();
        assert_eq!(s.placed_boxes().len(), 10);
        let (lo, hi) = s.bounds();
        assert!(lo.y.abs() < 1e-12, "legs stand on the floor: {lo}");
        assert!(hi.y > 1.0 && hi.y < 1.2);
    }
}
