//! Random forests for tests and benchmarks: chair-like trees of boxes with adjacency and
//! (implied, GRASS-style) symmetry nodes.

use rand::Rng;

use super::tree::Tree;
use crate::geom::{Obb, Symmetry, Vec3};
use crate::structure::{Hierarchy, Node};

/// A random tree with `leaves` leaves. Boxes follow a loose template (a seat, a back, legs
/// mirrored in x) so that a network has something to learn.
pub fn random_tree(leaves: usize, rng: &mut impl Rng) -> Tree {
    let leaves = leaves.max(1);
    let mut boxes = Vec::with_capacity(leaves);
    let mut h = Hierarchy {
        root: 0,
        nodes: Vec::new(),
    };
    let mut units = Vec::new();
    for i in 0..leaves {
        let slot = i % 4;
        let j = |rng: &mut _| rng_range(rng, -0.05, 0.05);
        let (c, l) = match slot {
            0 => (Vec3::new(j(rng), j(rng), j(rng)), Vec3::new(0.8, 0.1, 0.8)),
            1 => (Vec3::new(j(rng), 0.5 + j(rng), -0.4), Vec3::new(0.8, 0.9, 0.1)),
            2 => (Vec3::new(0.35, -0.4 + j(rng), 0.35), Vec3::new(0.08, 0.8, 0.08)),
            _ => (
                Vec3::new(
                    rng_range(rng, -0.5, 0.5),
                    rng_range(rng, -0.5, 0.8),
                    rng_range(rng, -0.5, 0.5),
                ),
                Vec3::new(
                    rng_range(rng, 0.05, 0.4),
                    rng_range(rng, 0.05, 0.4),
                    rng_range(rng, 0.05, 0.4),
                ),
            ),
        };
        let angle = rng_range(rng, -0.2, 0.2);
        let (s, co) = angle.sin_cos();
        let a1 = Vec3::new(co, 0.0, s);
        let a2 = Vec3::y();
        boxes.push(Obb::from_frame(c, l * rng_range(rng, 0.9, 1.1), a1, a2));
        let leaf = h.push(Node::Leaf { part: i });
        let unit = if slot == 2 || (slot == 3 && rng.random_bool(0.3)) {
            h.push(Node::Sym {
                child: leaf,
                symmetry: Symmetry::Reflect {
                    normal: Vec3::x(),
                    point: Vec3::zeros(),
                },
                copies: Vec::new(),
            })
        } else {
            leaf
        };
        units.push(unit);
    }
    while units.len() > 1 {
        let a = units.remove(rng.random_range(0..units.len()));
        let b = units.remove(rng.random_range(0..units.len()));
        let p = h.push(Node::Adj { left: a, right: b });
        units.push(p);
    }
    h.root = units[0];
    Tree {
        // Labelled as training data from shapes is (and as composition labels its boxes).
        boxes: boxes.iter().map(super::tree::canonical_box).collect(),
        hierarchy: h.compacted(),
    }
}

fn rng_range(rng: &mut impl Rng, lo: f64, hi: f64) -> f64 {
    rng.random_range(lo..hi)
}

/// `n` random trees with 2..=max_leaves leaves.
pub fn random_forest(n: usize, max_leaves: usize, rng: &mut impl Rng) -> Vec<Tree> {
    (0..n)
        .map(|_| {
            let k = rng.random_range(2..=max_leaves.max(2));
            random_tree(k, rng)
        })
        .collect()
}
