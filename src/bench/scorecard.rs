//! A plausibility scorecard that does not come from the model: measures of a shape's boxes that
//! anyone can check by hand. Merges of parts from different shapes have no ground truth, so
//! these stand in for the paper's learned plausibility CNN and user study:
//!
//! - connectivity: components of the contact graph (boxes within a small tolerance relative to
//!   the shape diagonal); boxes outside the largest component float;
//! - interpenetration: summed exact pairwise overlap volume over the total box volume;
//! - symmetry consistency: bilateral symmetry error, and how far the explicit copies of the
//!   hierarchy's symmetry groups are from exact images of their generators;
//! - physical support: the centre of mass (uniform solid boxes) lies over the support polygon.
//!
//! All measures run on the shape's placed boxes (implied symmetry instances generated), since
//! those are the physical pieces.

use super::plausibility::{bilateral_symmetry_error, support_with};
use crate::error::{Error, Result};
use crate::geom::contact::{overlap_volume, ContactGraph};
use crate::geom::Obb;
use crate::structure::{Node, Shape};
use serde::Serialize;

/// Settings of the scorecard.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ScorecardOptions {
    /// Boxes at most this far apart (relative to the shape diagonal) touch.
    pub contact_tolerance: f64,
    /// Box corners this close (relative to the diagonal) to the lowest point rest on the
    /// ground ([`support_with`]).
    pub ground_tolerance: f64,
}

impl Default for ScorecardOptions {
    fn default() -> Self {
        ScorecardOptions {
            contact_tolerance: 0.02,
            ground_tolerance: 0.03,
        }
    }
}

/// The measures of one shape. Lower is better for every field except `stands` and
/// `support_margin`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Scorecard {
    /// Parts of the shape (symmetry generators count once).
    pub parts: usize,
    /// Placed boxes (implied symmetry instances included).
    pub boxes: usize,
    /// Connected components of the contact graph.
    pub components: usize,
    /// Placed boxes outside the largest component (most boxes; ties: most volume).
    pub floating_boxes: usize,
    /// The smallest contact tolerance (relative to the diagonal) that would connect every box:
    /// the longest edge of a minimum spanning tree of box distances. 0 when all touch.
    pub connection_gap: f64,
    /// Sum over pairs of placed boxes of their exact overlap volume, over the sum of box volumes.
    pub interpenetration: f64,
    /// Pairs of placed boxes overlapping by more than 1% of the smaller box's volume.
    pub overlapping_pairs: usize,
    /// Mean distance of mirrored boxes to their nearest box, relative to the diagonal
    /// ([`bilateral_symmetry_error`]).
    pub bilateral_symmetry_error: f64,
    /// Symmetry nodes of the hierarchy.
    pub symmetry_groups: usize,
    /// Explicit copies in symmetry groups (implied instances are exact by construction).
    pub symmetry_copies: usize,
    /// Mean corner distance of each explicit copy to the exact image of its generator under the
    /// group, relative to the diagonal (0 without explicit copies).
    pub symmetry_copy_error: f64,
    /// Centre of mass over the support polygon.
    pub stands: bool,
    /// Signed distance of the centre of mass to the support polygon's edge, relative to the
    /// diagonal: positive inside.
    pub support_margin: f64,
    /// Box corners resting on the ground (see [`ScorecardOptions::ground_tolerance`]).
    pub ground_contacts: usize,
}

impl Scorecard {
    /// Scores a shape; a shape without parts, with non-finite or degenerate boxes, or with an
    /// invalid hierarchy is an error naming the shape and part.
    pub fn of(shape: &Shape, opts: &ScorecardOptions) -> Result<Scorecard> {
        shape.validate()?;
        for (name, v) in [
            ("contact tolerance", opts.contact_tolerance),
            ("ground tolerance", opts.ground_tolerance),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(Error::invalid(
                    "scorecard options",
                    format!("{name} {v} must be >= 0"),
                ));
            }
        }
        for (i, p) in shape.parts.iter().enumerate() {
            let b = &p.obb;
            let finite = b.center.iter().chain(b.lengths.iter()).all(|v| v.is_finite())
                && b.axes.iter().all(|a| a.iter().all(|v| v.is_finite()));
            if !finite {
                return Err(Error::invalid(
                    format!("shape {}, part {i}", shape.id),
                    "box has a NaN or infinite value",
                ));
            }
            if b.lengths.iter().any(|&l| l <= 0.0) {
                return Err(Error::invalid(
                    format!("shape {}, part {i}", shape.id),
                    format!("degenerate box: side lengths {:?}", b.lengths.as_slice()),
                ));
            }
        }
        let boxes: Vec<Obb> = shape.placed_boxes().iter().map(|b| b.obb).collect();
        let diag = crate::geom::contact::shape_diagonal(&boxes).max(1e-12);

        let graph = ContactGraph::build_abs(&boxes, opts.contact_tolerance * diag);
        let comps = graph.components();
        let volume = |c: &[usize]| c.iter().map(|&i| boxes[i].volume()).sum::<f64>();
        let largest = comps
            .iter()
            .max_by(|a, b| a.len().cmp(&b.len()).then(volume(a).total_cmp(&volume(b))))
            .map_or(0, Vec::len);

        let mut overlap = 0.0;
        let mut overlapping_pairs = 0;
        for i in 0..boxes.len() {
            for j in i + 1..boxes.len() {
                let v = overlap_volume(&boxes[i], &boxes[j]);
                overlap += v;
                if v > 0.01 * boxes[i].volume().min(boxes[j].volume()) {
                    overlapping_pairs += 1;
                }
            }
        }
        let total_volume: f64 = boxes.iter().map(Obb::volume).sum();

        let (groups, copies, copy_error) = symmetry_copy_error(shape);
        let s = support_with(&boxes, opts.ground_tolerance);
        Ok(Scorecard {
            parts: shape.parts.len(),
            boxes: boxes.len(),
            components: comps.len(),
            floating_boxes: boxes.len() - largest,
            connection_gap: connection_gap(&boxes) / diag,
            interpenetration: overlap / total_volume.max(1e-300),
            overlapping_pairs,
            bilateral_symmetry_error: bilateral_symmetry_error(&boxes),
            symmetry_groups: groups,
            symmetry_copies: copies,
            symmetry_copy_error: copy_error / diag,
            stands: s.stands,
            support_margin: s.margin,
            ground_contacts: s.contact_points,
        })
    }
}

impl Scorecard {
    /// Column names of [`Scorecard::csv_row`].
    pub const CSV_FIELDS: [&'static str; 14] = [
        "parts",
        "boxes",
        "components",
        "floating_boxes",
        "connection_gap",
        "interpenetration",
        "overlapping_pairs",
        "bilateral_symmetry_error",
        "symmetry_groups",
        "symmetry_copies",
        "symmetry_copy_error",
        "stands",
        "support_margin",
        "ground_contacts",
    ];

    /// The fields as comma-separated values (booleans as 0/1).
    pub fn csv_row(&self) -> String {
        [
            self.parts.to_string(),
            self.boxes.to_string(),
            self.components.to_string(),
            self.floating_boxes.to_string(),
            format!("{:.6}", self.connection_gap),
            format!("{:.6}", self.interpenetration),
            self.overlapping_pairs.to_string(),
            format!("{:.6}", self.bilateral_symmetry_error),
            self.symmetry_groups.to_string(),
            self.symmetry_copies.to_string(),
            format!("{:.6}", self.symmetry_copy_error),
            u8::from(self.stands).to_string(),
            format!("{:.6}", self.support_margin),
            self.ground_contacts.to_string(),
        ]
        .join(",")
    }
}

/// Longest edge of a minimum spanning tree of the box distances
/// ([`crate::geom::contact::spanning_tree_gaps`]).
pub fn connection_gap(boxes: &[Obb]) -> f64 {
    crate::geom::contact::spanning_tree_gaps(boxes)
        .into_iter()
        .fold(0.0, f64::max)
}

/// (symmetry nodes, explicit copies, mean absolute corner distance of a copy to its
/// generator's exact image).
fn symmetry_copy_error(shape: &Shape) -> (usize, usize, f64) {
    let Some(h) = &shape.hierarchy else {
        return (0, 0, 0.0);
    };
    let mut groups = 0;
    let mut copies = 0;
    let mut sum = 0.0;
    for id in h.post_order() {
        let Node::Sym { symmetry, .. } = &h.nodes[id] else {
            continue;
        };
        groups += 1;
        for (k, generator, copy) in h.sym_instances(id) {
            let exact = symmetry.apply(&shape.parts[generator].obb, k);
            sum += exact.corner_distance(&shape.parts[copy].obb);
            copies += 1;
        }
    }
    (groups, copies, if copies > 0 { sum / copies as f64 } else { 0.0 })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geom::{Symmetry, Vec3};
    use crate::structure::{Hierarchy, Part};

    fn bx(c: [f64; 3], l: [f64; 3]) -> Part {
        Part::from_obb(Obb::axis_aligned(c.into(), l.into()))
    }

    /// A 2 x 0.1 x 1 top at height 1 on four 0.1 x 0.95 x 0.1 legs that reach it exactly.
    fn table() -> Vec<Part> {
        let mut v = vec![bx([0.0, 1.0, 0.0], [2.0, 0.1, 1.0])];
        for (x, z) in [(-0.9, -0.4), (0.9, -0.4), (-0.9, 0.4), (0.9, 0.4)] {
            v.push(bx([x, 0.475, z], [0.1, 0.95, 0.1]));
        }
        v
    }

    fn card(parts: Vec<Part>) -> Scorecard {
        Scorecard::of(&Shape::new("t", parts, None), &ScorecardOptions::default()).unwrap()
    }

    #[test]
    fn a_sound_table_scores_clean() {
        let s = card(table());
        assert_eq!((s.parts, s.boxes, s.components, s.floating_boxes), (5, 5, 1, 0));
        assert_eq!(s.connection_gap, 0.0);
        assert!(s.interpenetration.abs() < 1e-12, "{s:?}");
        assert_eq!(s.overlapping_pairs, 0);
        assert!(s.bilateral_symmetry_error < 1e-9);
        assert!(s.stands && s.support_margin > 0.1);
        assert_eq!((s.symmetry_groups, s.symmetry_copies), (0, 0));
    }

    #[test]
    fn a_floating_box_is_counted_with_its_gap() {
        let mut parts = table();
        // A 0.2 cube hovering 0.5 above the top's upper face (y = 1.05).
        parts.push(bx([0.0, 1.65, 0.0], [0.2, 0.2, 0.2]));
        let s = card(parts.clone());
        assert_eq!((s.components, s.floating_boxes), (2, 1));
        let diag = crate::geom::contact::shape_diagonal(&Shape::new("t", parts, None).boxes());
        assert!((s.connection_gap * diag - 0.5).abs() < 1e-9, "{s:?}");
        // Two legs cut short float together: 2 floating boxes, 3 components.
        let mut short = table();
        for leg in &mut short[1..3] {
            leg.obb.lengths.y = 0.5;
            leg.obb.center.y = 0.25;
        }
        let s = card(short);
        assert_eq!((s.components, s.floating_boxes), (3, 2));
    }

    #[test]
    fn overlap_volume_is_exact() {
        let mut parts = table();
        // A 0.4 cube sunk 0.1 into the top from above: it shares 0.4 x 0.1 x 0.4 with it.
        parts.push(bx([0.0, 1.15, 0.0], [0.4, 0.4, 0.4]));
        let s = card(parts.clone());
        let total: f64 = parts.iter().map(|p| p.obb.volume()).sum();
        assert!((s.interpenetration - 0.016 / total).abs() < 1e-12, "{s:?}");
        assert_eq!(s.overlapping_pairs, 1);
        assert_eq!(s.floating_boxes, 0);
    }

    #[test]
    fn a_tipping_shape_is_detected() {
        let mut parts = table();
        // Shift the top far to the right: its mass hangs beyond the legs.
        parts[0].obb.center.x = 1.6;
        parts[0].obb.lengths.x = 5.2;
        let s = card(parts);
        assert!(!s.stands && s.support_margin < 0.0, "{s:?}");
        assert_eq!(s.floating_boxes, 0);
    }

    #[test]
    fn symmetry_copies_measure_their_drift() {
        // Leg 1 generates leg 2 by the mirror x -> -x; leg 2 drifts 0.05 along z.
        let mut parts = table();
        parts[2].obb.center.x = -0.9;
        parts[1].obb.center.x = 0.9;
        parts[2].obb.center.z += 0.05;
        let mut h = Hierarchy {
            root: 0,
            nodes: vec![],
        };
        let l0 = h.push(Node::Leaf { part: 0 });
        let l1 = h.push(Node::Leaf { part: 1 });
        let sym = h.push(Node::Sym {
            child: l1,
            symmetry: Symmetry::Reflect {
                normal: Vec3::x(),
                point: Vec3::zeros(),
            },
            copies: vec![2],
        });
        let a = h.push(Node::Adj { left: l0, right: sym });
        let l3 = h.push(Node::Leaf { part: 3 });
        let b = h.push(Node::Adj { left: a, right: l3 });
        let l4 = h.push(Node::Leaf { part: 4 });
        h.root = h.push(Node::Adj { left: b, right: l4 });
        let shape = Shape::new("t", parts.clone(), Some(h));
        let s = Scorecard::of(&shape, &ScorecardOptions::default()).unwrap();
        let diag = shape.diagonal();
        assert_eq!((s.symmetry_groups, s.symmetry_copies), (1, 1));
        assert!((s.symmetry_copy_error * diag - 0.05).abs() < 1e-9, "{s:?}");
    }

    #[test]
    fn implied_instances_are_scored_as_boxes() {
        // One leg generator mirrored twice (x and z) gives all four legs.
        let parts = vec![table()[0].clone(), table()[4].clone()];
        let mut h = Hierarchy {
            root: 0,
            nodes: vec![],
        };
        let top = h.push(Node::Leaf { part: 0 });
        let leg = h.push(Node::Leaf { part: 1 });
        let mirror = |n: Vec3| Symmetry::Reflect {
            normal: n,
            point: Vec3::zeros(),
        };
        let sx = h.push(Node::Sym {
            child: leg,
            symmetry: mirror(Vec3::x()),
            copies: vec![],
        });
        let sz = h.push(Node::Sym {
            child: sx,
            symmetry: mirror(Vec3::z()),
            copies: vec![],
        });
        h.root = h.push(Node::Adj { left: top, right: sz });
        let s = Scorecard::of(&Shape::new("t", parts, Some(h)), &ScorecardOptions::default()).unwrap();
        assert_eq!((s.parts, s.boxes, s.floating_boxes), (2, 5, 0));
        assert_eq!((s.symmetry_groups, s.symmetry_copies), (2, 0));
        assert!(s.stands && s.bilateral_symmetry_error < 1e-9);
    }

    #[test]
    fn bad_boxes_are_errors_naming_the_part() {
        let mut parts = table();
        parts[3].obb.center.y = f64::NAN;
        let e = Scorecard::of(&Shape::new("t", parts, None), &ScorecardOptions::default()).unwrap_err();
        assert!(e.to_string().contains("part 3"), "{e}");
        let mut parts = table();
        parts[2].obb.lengths.x = 0.0;
        let e = Scorecard::of(&Shape::new("t", parts, None), &ScorecardOptions::default()).unwrap_err();
        assert!(e.to_string().contains("degenerate"), "{e}");
        assert!(Scorecard::of(&Shape::new("t", vec![], None), &ScorecardOptions::default()).is_err());
    }
}
