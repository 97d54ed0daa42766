//! The composition energy: the prior's VQ error summed over the hierarchy's nodes (the paper's
//! energy), plus three physical terms the prior does not see: detachment, support and contact.
//!
//! Measured on real test chairs, the learned energy is nearly blind to contact (lowering a
//! chair's legs by 10% of its diagonal raised it by 2% on average), so composition also counts
//! how far apart the shape's pieces are: the edges of a minimum spanning tree of the box
//! distances, each beyond a small tolerance, summed relative to the diagonal. A real shape whose
//! parts touch pays nothing; legs hanging under a seat pay their gap. A shape whose centre of
//! mass lies outside its support polygon ([`crate::geom::support`]) pays how far outside.
//! Each pair of boxes that touch takes a little energy off: a chair whose front legs run up
//! through the seat to the arms still holds together with its legs lowered, but the arms no
//! longer rest on them (of 476 test chairs lowered 5%, 426 lose a touching pair, 4 gain one).
//! The weights are fitted on training chairs (`scores bench energy`, see docs/results.md).
//! Composition counts the contact term where boxes move (adjustments), not where a source is
//! placed (sinking one source into the other touches more pairs too) or parts are added or
//! removed (those are judged by the mean node error).

use crate::geom::contact::spanning_tree_gaps;
use crate::geom::Obb;
use crate::structure::Shape;
use serde::{Deserialize, Serialize};

/// How the detachment term enters the energy.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct EnergyWeights {
    /// Energy per unit of detachment (0: the paper's energy alone).
    pub detachment: f64,
    /// Gaps up to this share of the diagonal cost nothing (boxes fitted to meshes rarely
    /// touch exactly).
    pub tolerance: f64,
    /// Energy per unit of the centre of mass's distance outside the support polygon
    /// (relative to the diagonal; 0: not counted).
    pub support: f64,
    /// Box corners this close to the lowest point (relative to the diagonal) rest on the
    /// ground, as the plausibility scorecard counts them.
    pub ground_tolerance: f64,
    /// Energy taken off per pair of boxes that touch (within `tolerance`; 0: not counted).
    #[serde(default)]
    pub contact: f64,
}

/// The fitted weights (see the module docs).
pub const DETACHMENT_WEIGHT: f64 = 60.0;
/// Fitted weight of the support term ([`EnergyWeights::support`]).
pub const SUPPORT_WEIGHT: f64 = 20.0;
/// Fitted weight of the contact term ([`EnergyWeights::contact`]).
pub const CONTACT_WEIGHT: f64 = 0.44;

impl Default for EnergyWeights {
    fn default() -> Self {
        EnergyWeights {
            detachment: DETACHMENT_WEIGHT,
            tolerance: 0.01,
            support: SUPPORT_WEIGHT,
            ground_tolerance: 0.03,
            contact: CONTACT_WEIGHT,
        }
    }
}

impl EnergyWeights {
    /// The paper's energy: the VQ error alone.
    pub fn prior_only() -> Self {
        EnergyWeights {
            detachment: 0.0,
            support: 0.0,
            contact: 0.0,
            ..Default::default()
        }
    }
}

/// Sum over the spanning tree's edges of how far each exceeds `tolerance`, relative to the
/// diagonal of the boxes' bounds (0 when every piece touches another within the tolerance).
pub fn detachment_of(boxes: &[Obb], tolerance: f64) -> f64 {
    let diag = crate::geom::contact::shape_diagonal(boxes).max(1e-12);
    spanning_tree_gaps(boxes)
        .into_iter()
        .map(|g| (g / diag - tolerance).max(0.0))
        .sum()
}

/// [`detachment_of`] the shape's placed boxes.
pub fn detachment(shape: &Shape, tolerance: f64) -> f64 {
    let boxes: Vec<Obb> = shape.placed_boxes().iter().map(|b| b.obb).collect();
    detachment_of(&boxes, tolerance)
}

/// How far the centre of mass of the boxes lies outside their support polygon, relative to
/// the diagonal (0 when the shape stands).
pub fn overhang_of(boxes: &[Obb], ground_tolerance: f64) -> f64 {
    (-crate::geom::support::support_with(boxes, ground_tolerance).margin).max(0.0)
}

/// The physical terms of a shape's energy: detachment and overhang, weighted, less the contact
/// credit ([`contact_credit`]).
pub fn physical(shape: &Shape, weights: &EnergyWeights) -> f64 {
    if weights.detachment == 0.0 && weights.support == 0.0 && weights.contact == 0.0 {
        return 0.0;
    }
    let boxes: Vec<Obb> = shape.placed_boxes().iter().map(|b| b.obb).collect();
    let mut e = 0.0;
    if weights.detachment != 0.0 {
        e += weights.detachment * detachment_of(&boxes, weights.tolerance);
    }
    if weights.support != 0.0 {
        e += weights.support * overhang_of(&boxes, weights.ground_tolerance);
    }
    e - credit_of(&boxes, weights)
}

/// What the contact term takes off the shape's energy (0 when it is not counted).
pub fn contact_credit(shape: &Shape, weights: &EnergyWeights) -> f64 {
    if weights.contact == 0.0 {
        return 0.0;
    }
    let boxes: Vec<Obb> = shape.placed_boxes().iter().map(|b| b.obb).collect();
    credit_of(&boxes, weights)
}

/// [`contact_credit`] of placed boxes.
fn credit_of(boxes: &[Obb], weights: &EnergyWeights) -> f64 {
    if weights.contact == 0.0 {
        return 0.0;
    }
    weights.contact * touching_pairs_of(boxes, weights.tolerance) as f64
}

/// Pairs of the boxes that touch within `tolerance` of their diagonal: what the contact term
/// counts.
pub fn touching_pairs_of(boxes: &[Obb], tolerance: f64) -> usize {
    let tol = tolerance * crate::geom::contact::shape_diagonal(boxes);
    crate::geom::contact::touching_pairs(boxes, tol)
}

/// The energy of a shape whose node errors sum to `prior`.
pub fn combine(prior: f64, shape: &Shape, weights: &EnergyWeights) -> f64 {
    prior + physical(shape, weights)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geom::Vec3;

    #[test]
    fn detachment_is_the_gap_beyond_the_tolerance() {
        let cube = |x: f64| Obb::axis_aligned(Vec3::new(x, 0.0, 0.0), Vec3::repeat(1.0));
        // Touching cubes: nothing. Bounds span 3 x 1 x 1, diagonal sqrt(11).
        assert_eq!(detachment_of(&[cube(0.0), cube(1.0), cube(2.0)], 0.01), 0.0);
        // The third cube 0.5 away: one edge of 0.5 over a diagonal of sqrt(3.5^2 + 2).
        let d = (3.5f64 * 3.5 + 2.0).sqrt();
        let got = detachment_of(&[cube(0.0), cube(1.0), cube(2.5)], 0.01);
        assert!((got - (0.5 / d - 0.01)).abs() < 1e-9, "{got}");
        // Two gaps add up.
        let two = detachment_of(&[cube(0.0), cube(1.5), cube(3.0)], 0.0);
        let d = (4.0f64 * 4.0 + 2.0).sqrt();
        assert!((two - 1.0 / d).abs() < 1e-9, "{two}");
    }

    #[test]
    fn every_touching_pair_takes_the_contact_weight_off() {
        let cube = |x: f64, y: f64| Obb::axis_aligned(Vec3::new(x, y, 0.0), Vec3::repeat(1.0));
        let weights = EnergyWeights {
            detachment: 0.0,
            support: 0.0,
            contact: 0.5,
            ..Default::default()
        };
        let energy = |boxes: Vec<Obb>| {
            let n = boxes.len();
            let parts = boxes.into_iter().map(crate::structure::Part::from_obb).collect();
            let h = crate::structure::Hierarchy::chain(n);
            physical(&Shape::new("s", parts, Some(h)), &weights)
        };
        // A row of three: two pairs touch.
        assert!((energy(vec![cube(0.0, 0.0), cube(1.0, 0.0), cube(2.0, 0.0)]) + 1.0).abs() < 1e-12);
        // A stool: a seat on two legs that also touch each other (three pairs); lowered by a
        // tenth, the seat touches nothing (one pair).
        let stool = |dy: f64| {
            vec![
                Obb::axis_aligned(Vec3::new(0.5, 1.0, 0.0), Vec3::new(2.0, 1.0, 1.0)),
                cube(0.0, dy),
                cube(1.0, dy),
            ]
        };
        assert!((energy(stool(0.0)) + 1.5).abs() < 1e-12);
        assert!((energy(stool(-0.1)) + 0.5).abs() < 1e-12);
    }
}
