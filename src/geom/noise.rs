//! Random perturbations of boxes: the noise StructMerge adds to its inputs and training adds
//! to its noisy samples ([`perturb_box`], [`random_direction`]).

use crate::geom::{Obb, Vec3};
use rand::Rng;
use rand_distr::{Distribution, Normal};

/// Gaussian noise on the 12 box parameters: centre and lengths get sigma = `level * scale`,
/// axes sigma = `level` (then re-orthonormalised); lengths stay positive.
pub fn perturb_box(b: &Obb, level: f64, scale: f64, rng: &mut impl Rng) -> Obb {
    if level <= 0.0 {
        return *b;
    }
    let n = Normal::new(0.0, 1.0).expect("unit normal");
    let mut g = || Vec3::new(n.sample(rng), n.sample(rng), n.sample(rng));
    let center = b.center + g() * (level * scale);
    let lengths = (b.lengths + g() * (level * scale)).map(|l| l.max(b.lengths.max() * 0.02).max(1e-6));
    let a1 = b.axes[0] + g() * level;
    let a2 = b.axes[1] + g() * level;
    if a1.cross(&a2).norm() < 1e-6 {
        return Obb::from_frame(center, lengths, b.axes[0], b.axes[1]);
    }
    Obb::from_frame(center, lengths, a1, a2)
}

/// A random unit direction.
pub fn random_direction(rng: &mut impl Rng) -> Vec3 {
    let n = Normal::new(0.0, 1.0).expect("unit normal");
    loop {
        let v = Vec3::new(n.sample(rng), n.sample(rng), n.sample(rng));
        if v.norm() > 1e-6 {
            return v.normalize();
        }
    }
}
