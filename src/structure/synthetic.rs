//! Synthetic part layouts with known symmetry groups, made by expanding symmetric generators
//! with [`Symmetry::expand`]: test and benchmark input for the hierarchy builder.

use crate::geom::{Obb, Symmetry, Vec3};
use crate::structure::builder::{build_hierarchy, BuildOptions};
use crate::structure::{Part, Shape};
use nalgebra::Rotation3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Boxes (part i = box i) and the groups of parts that are symmetric by construction.
#[derive(Debug, Clone, PartialEq)]
pub struct SyntheticShape {
    /// The part boxes; part `i` of the shape is `boxes[i]`.
    pub boxes: Vec<Obb>,
    /// Each group lists its parts in hierarchy order (generator parts, then the parts of each
    /// instance). Groups are disjoint or nested: a group of groups lists the inner group's
    /// parts, then the copies of its instances, and each instance of the inner group is listed
    /// as a group too (which of them is the generator is arbitrary).
    pub groups: Vec<Vec<usize>>,
}

impl SyntheticShape {
    /// A [`Shape`] of these boxes (part i = box i) with the hierarchy the builder finds
    /// for them, of category `chair`: test and example input for composition.
    pub fn to_shape(&self, id: &str) -> Shape {
        let hierarchy = build_hierarchy(&self.boxes, &BuildOptions::default());
        let parts = self.boxes.iter().copied().map(Part::from_obb).collect();
        let mut shape = Shape::new(id, parts, Some(hierarchy));
        shape.category = Some("chair".into());
        shape
    }

    fn push(&mut self, b: Obb) -> usize {
        self.boxes.push(b);
        self.boxes.len() - 1
    }

    /// Adds the instances of `symmetry` on `generator` as parts and records them as a group.
    fn push_group(&mut self, generator: Obb, symmetry: &Symmetry) -> Vec<usize> {
        let parts: Vec<usize> = symmetry
            .expand(&generator)
            .into_iter()
            .map(|b| self.push(b))
            .collect();
        self.groups.push(parts.clone());
        parts
    }

    /// Adds instances 1.. of `symmetry` on the parts of group `inner` (all of instance 1, then
    /// instance 2, ...) and records each instance of `inner` (a group too) and the group of
    /// groups.
    fn nest_group(&mut self, inner: &[usize], symmetry: &Symmetry) -> Vec<usize> {
        let mut parts = inner.to_vec();
        for k in 1..symmetry.count() {
            let image: Vec<usize> = inner
                .iter()
                .map(|&p| {
                    let b = symmetry.apply(&self.boxes[p], k);
                    self.push(b)
                })
                .collect();
            parts.extend_from_slice(&image);
            self.groups.push(image);
        }
        self.groups.push(parts.clone());
        parts
    }

    /// The same shape with parts renumbered by a seeded shuffle (so a builder cannot lean on
    /// part order).
    pub fn shuffled(&self, seed: u64) -> SyntheticShape {
        let n = self.boxes.len();
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut order: Vec<usize> = (0..n).collect();
        for i in (1..n).rev() {
            order.swap(i, rng.random_range(0..=i));
        }
        // order[new] = old.
        let mut new_of = vec![0; n];
        for (new, &old) in order.iter().enumerate() {
            new_of[old] = new;
        }
        SyntheticShape {
            boxes: order.iter().map(|&old| self.boxes[old]).collect(),
            groups: self
                .groups
                .iter()
                .map(|g| g.iter().map(|&p| new_of[p]).collect())
                .collect(),
        }
    }

    /// The same shape moved by `offset`.
    pub fn translated(&self, offset: &Vec3) -> SyntheticShape {
        SyntheticShape {
            boxes: self.boxes.iter().map(|b| b.translated(offset)).collect(),
            groups: self.groups.clone(),
        }
    }
}

fn aa(c: [f64; 3], l: [f64; 3]) -> Obb {
    Obb::axis_aligned(c.into(), l.into())
}

fn reflect_x() -> Symmetry {
    Symmetry::Reflect {
        normal: Vec3::x(),
        point: Vec3::zeros(),
    }
}

fn reflect_z() -> Symmetry {
    Symmetry::Reflect {
        normal: Vec3::z(),
        point: Vec3::zeros(),
    }
}

/// A four-legged chair: seat 0, back 1, legs 2..6 (front-left, front-right, back-left,
/// back-right), arms 6 and 7 when `arms`. The seat is not square, so the legs form two
/// reflection pairs across x = 0, related by the reflection across z = 0: groups [2, 3],
/// [4, 5] and [2, 3, 4, 5] (a group of groups), and the arms [6, 7].
pub fn chair(arms: bool) -> SyntheticShape {
    let mut s = SyntheticShape {
        boxes: vec![
            aa([0.0, 0.45, 0.0], [0.5, 0.05, 0.44]),
            aa([0.0, 0.75, -0.2], [0.5, 0.55, 0.04]),
        ],
        groups: Vec::new(),
    };
    let pair = s.push_group(aa([0.22, 0.21, 0.19], [0.04, 0.42, 0.05]), &reflect_x());
    s.nest_group(&pair, &reflect_z());
    if arms {
        s.push_group(aa([0.23, 0.62, 0.0], [0.04, 0.04, 0.4]), &reflect_x());
    }
    s
}

/// A random chair-like structure, always with a seat and a back: either four legs (a
/// reflection pair of reflection pairs) or a swivel base (column plus a ring of 3 to 6 feet), optionally arms (a
/// pair), and optionally a row of 3 to 5 back slats (a translation).
pub fn random_chair(seed: u64) -> SyntheticShape {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let w = rng.random_range(0.4..0.7);
    // Not square, so four legs are not also a 4-fold rotation.
    let d = w * rng.random_range(0.7..0.85);
    let h = rng.random_range(0.35..0.55);
    let t = rng.random_range(0.03..0.07);
    let mut back_h: f64 = rng.random_range(0.3..0.7);
    if (back_h - d).abs() < 0.1 {
        // Keep seat and back from being mirror images of each other across a 45-degree plane.
        back_h += 0.2;
    }
    let mut s = SyntheticShape {
        boxes: vec![aa([0.0, h, 0.0], [w, t, d])],
        groups: Vec::new(),
    };
    let slats = rng.random_bool(0.4);
    if slats {
        // Two posts and a top rail; 3..5 slats between them.
        let post = aa([w / 2.0 - 0.02, h + back_h / 2.0, -d / 2.0], [0.04, back_h, 0.04]);
        s.push_group(post, &reflect_x());
        s.push(aa([0.0, h + back_h, -d / 2.0], [w, 0.06, 0.04]));
        let count = rng.random_range(3..=5u32);
        let gap = (w - 0.04) / (count + 1) as f64;
        let slat = aa(
            [-w / 2.0 + 0.02 + gap, h + back_h / 2.0, -d / 2.0],
            [0.025, back_h - 0.06, 0.02],
        );
        s.push_group(
            slat,
            &Symmetry::Translate {
                displacement: Vec3::new(gap, 0.0, 0.0),
                count,
            },
        );
    } else {
        s.push(aa([0.0, h + back_h / 2.0, -d / 2.0], [w, back_h, t * 0.6]));
    }
    if rng.random_bool(0.6) {
        let lt = rng.random_range(0.03..0.06);
        let leg = aa([w / 2.0 - lt, h / 2.0, d / 2.0 - lt], [lt, h - t / 2.0, lt * 1.3]);
        let pair = s.push_group(leg, &reflect_x());
        s.nest_group(&pair, &reflect_z());
    } else {
        let col_h = h * 0.7;
        s.push(aa([0.0, h - col_h / 2.0, 0.0], [0.06, col_h, 0.06]));
        let count = rng.random_range(3..=6u32);
        let foot_len = rng.random_range(0.2..0.35);
        let foot = aa([foot_len / 2.0, 0.03, 0.0], [foot_len, 0.04, 0.05]);
        // Tilt the feet a little so the ring is not also a set of reflections.
        let yaw = Rotation3::from_axis_angle(&Vec3::y_axis(), rng.random_range(0.0..1.0));
        let foot = foot.rotated_about(&yaw, &Vec3::zeros());
        s.push_group(
            foot,
            &Symmetry::Rotate {
                axis: Vec3::y(),
                point: Vec3::zeros(),
                count,
            },
        );
    }
    if rng.random_bool(0.5) {
        let arm = aa([w / 2.0 + 0.02, h + 0.2, 0.0], [0.04, 0.04, d * 0.8]);
        s.push_group(arm, &reflect_x());
    }
    s
}

fn random_rotation(rng: &mut ChaCha8Rng) -> Rotation3<f64> {
    Rotation3::from_euler_angles(
        rng.random_range(-3.0..3.0),
        rng.random_range(-1.5..1.5),
        rng.random_range(-3.0..3.0),
    )
}

fn random_box(rng: &mut ChaCha8Rng, center: Vec3, size: f64) -> Obb {
    let r = random_rotation(rng);
    let l = Vec3::new(
        rng.random_range(0.2..1.0),
        rng.random_range(0.2..1.0),
        rng.random_range(0.2..1.0),
    ) * size;
    Obb::from_frame(center, l, r * Vec3::x(), r * Vec3::y())
}

/// `n` boxes in cells of a grid (4 cells along z, then up along y): each cell has a hub box and
/// one symmetric module around it (a pair mirrored across x = 0, a ring of 3..6 around a
/// vertical axis, or a row of 3..5), all with random sizes and orientations (so there are no
/// accidental symmetries). Then shuffled.
pub fn random_structured(n: usize, seed: u64) -> SyntheticShape {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut s = SyntheticShape {
        boxes: Vec::new(),
        groups: Vec::new(),
    };
    let mut cell = 0;
    while s.boxes.len() < n {
        let o = Vec3::new(0.0, 1.5 * (cell / 4) as f64, 2.0 * (cell % 4) as f64);
        cell += 1;
        let hub = random_box(&mut rng, o + Vec3::new(0.0, 0.6, 0.0), 0.8);
        s.push(hub);
        let left = n - s.boxes.len();
        match rng.random_range(0..4) {
            0 | 1 if left >= 2 => {
                let c = Vec3::new(rng.random_range(0.4..0.8), 0.6, rng.random_range(-0.4..0.4));
                let g = random_box(&mut rng, o + c, 0.3);
                s.push_group(g, &reflect_x());
            }
            2 if left >= 3 => {
                let count = rng.random_range(3..=6usize).min(left) as u32;
                let r = rng.random_range(0.5..0.8);
                let g = random_box(&mut rng, o + Vec3::new(r, 0.6, 0.0), 0.25);
                s.push_group(
                    g,
                    &Symmetry::Rotate {
                        axis: Vec3::y(),
                        point: o,
                        count,
                    },
                );
            }
            3 if left >= 3 => {
                let count = rng.random_range(3..=5usize).min(left) as u32;
                let g = random_box(&mut rng, o + Vec3::new(0.5, 0.2, -0.6), 0.2);
                let step = Vec3::new(0.0, rng.random_range(-0.1..0.1), 1.2 / count as f64);
                s.push_group(
                    g,
                    &Symmetry::Translate {
                        displacement: step,
                        count,
                    },
                );
            }
            _ => {}
        }
    }
    s.shuffled(seed ^ 0x9e37_79b9)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn groups_are_what_they_claim() {
        for s in [chair(true), random_chair(4), random_structured(40, 1)] {
            assert!(s.groups.iter().all(|g| g.len() >= 2));
            // Disjoint or nested, never overlapping otherwise.
            for a in &s.groups {
                for b in &s.groups {
                    let shared = a.iter().filter(|p| b.contains(p)).count();
                    assert!(shared == 0 || shared == a.len().min(b.len()), "{a:?} {b:?}");
                }
                assert!(a.iter().all(|&p| p < s.boxes.len()));
            }
        }
        // The chair's legs: a pair and the pair of pairs, mirrored in z.
        let c = chair(false);
        assert_eq!(c.groups, vec![vec![2, 3], vec![4, 5], vec![2, 3, 4, 5]]);
        assert!((c.boxes[5].center - Vec3::new(-0.22, 0.21, -0.19)).norm() < 1e-15);
        assert_eq!(random_structured(37, 2).boxes.len(), 37);
        assert_eq!(random_structured(1, 2).boxes.len(), 1);
        let a = random_structured(30, 5);
        assert_eq!(a, random_structured(30, 5));
    }
}
