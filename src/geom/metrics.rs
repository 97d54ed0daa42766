//! Box errors that do not depend on how a box is parameterised: [`box_error`] between two
//! boxes and [`merge_error`] summed over corresponding parts (the StructMerge score).

use crate::geom::{Obb, Vec3};

/// The 12 parameters of `b` written in the axis order and signs closest to `reference`
/// (a box has 24 right-handed parameterisations; the error must not depend on which one a
/// decoder happens to output).
pub fn params_aligned_to(b: &Obb, reference: &Obb) -> [f64; 12] {
    let mut best = b.to_params();
    let mut best_d = f64::INFINITY;
    for perm in [[0, 1, 2], [1, 2, 0], [2, 0, 1], [0, 2, 1], [2, 1, 0], [1, 0, 2]] {
        for signs in 0..4u8 {
            let s1 = if signs & 1 == 1 { -1.0 } else { 1.0 };
            let s2 = if signs & 2 == 2 { -1.0 } else { 1.0 };
            let a1 = b.axes[perm[0]] * s1;
            let a2 = b.axes[perm[1]] * s2;
            let lengths = Vec3::new(b.lengths[perm[0]], b.lengths[perm[1]], b.lengths[perm[2]]);
            let c = Obb {
                center: b.center,
                lengths,
                axes: [a1, a2, a1.cross(&a2)],
            };
            let p = c.to_params();
            let d: f64 = p
                .iter()
                .zip(reference.to_params().iter())
                .map(|(x, y)| (x - y) * (x - y))
                .sum();
            if d < best_d {
                best_d = d;
                best = p;
            }
        }
    }
    best
}

/// Squared L2 distance between the ground-truth box parameters and the output's, invariant to
/// how the output box is parameterised.
pub fn box_error(output: &Obb, truth: &Obb) -> f64 {
    params_aligned_to(output, truth)
        .iter()
        .zip(truth.to_params().iter())
        .map(|(x, y)| (x - y) * (x - y))
        .sum()
}

/// Merge error: the sum of [`box_error`] over corresponding parts (part i of the output is part
/// i of the ground truth).
pub fn merge_error(output: &[Obb], truth: &[Obb]) -> f64 {
    output.iter().zip(truth).map(|(o, t)| box_error(o, t)).sum()
}
