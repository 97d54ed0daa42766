//! Symmetry groups (reflection, rotation, translation) and their GRASS 8-parameter encoding.

use super::obb::{Obb, Vec3};
use crate::error::{Error, Result};
use nalgebra::{Matrix3, Rotation3, Unit};
use serde::{Deserialize, Serialize};

/// A symmetry group acting on a generator. `count` is the number of instances including the
/// generator itself (a reflection always has two).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "lowercase", deny_unknown_fields)]
pub enum Symmetry {
    /// Mirror across the plane through `point` with unit `normal`.
    Reflect {
        /// Unit normal of the mirror plane.
        normal: Vec3,
        /// Any point on the mirror plane, in shape units.
        point: Vec3,
    },
    /// `count` copies spaced by 2*pi/count around the line through `point` along unit `axis`.
    Rotate {
        /// Unit direction of the rotation axis (copies turn by the right-hand rule).
        axis: Vec3,
        /// Any point on the rotation axis, in shape units.
        point: Vec3,
        /// Number of copies including the generator, `2..=MAX_INSTANCES`.
        count: u32,
    },
    /// `count` copies, copy k moved by k * `displacement`.
    Translate {
        /// Offset from one copy to the next, in shape units (nonzero; not normalised).
        displacement: Vec3,
        /// Number of copies including the generator, `2..=MAX_INSTANCES`.
        count: u32,
    },
}

/// The GRASS type codes (first of the 8 numbers).
pub const GRASS_ROTATE: f64 = -1.0;
/// GRASS type code of a translation (see [`GRASS_ROTATE`]).
pub const GRASS_TRANSLATE: f64 = 0.0;
/// GRASS type code of a reflection (see [`GRASS_ROTATE`]).
pub const GRASS_REFLECT: f64 = 1.0;

/// Most instances a group may have; more would be a corrupt file rather than a shape.
pub const MAX_INSTANCES: u32 = 64;

impl Symmetry {
    /// Checks the numbers and normalises directions.
    pub fn validated(self) -> Result<Self> {
        fn unit(v: Vec3, what: &str) -> Result<Vec3> {
            if v.iter().any(|x| !x.is_finite()) {
                return Err(Error::invalid("symmetry", format!("{what} is NaN or infinite")));
            }
            let n = v.norm();
            if n < 1e-9 {
                return Err(Error::invalid("symmetry", format!("{what} has zero length")));
            }
            // Keep an already-unit vector bit-for-bit so file round trips are exact.
            Ok(if (n - 1.0).abs() < 1e-12 { v } else { v / n })
        }
        fn finite(v: Vec3, what: &str) -> Result<Vec3> {
            if v.iter().any(|x| !x.is_finite()) {
                return Err(Error::invalid("symmetry", format!("{what} is NaN or infinite")));
            }
            if v.iter().any(|x| x.abs() > crate::geom::obb::MAX_COORDINATE) {
                return Err(Error::invalid(
                    "symmetry",
                    format!("{what} exceeds {:e}", crate::geom::obb::MAX_COORDINATE),
                ));
            }
            Ok(v)
        }
        fn count_ok(count: u32) -> Result<u32> {
            if !(2..=MAX_INSTANCES).contains(&count) {
                return Err(Error::invalid(
                    "symmetry",
                    format!("instance count {count} must be between 2 and {MAX_INSTANCES}"),
                ));
            }
            Ok(count)
        }
        Ok(match self {
            Symmetry::Reflect { normal, point } => Symmetry::Reflect {
                normal: unit(normal, "reflection normal")?,
                point: finite(point, "reflection point")?,
            },
            Symmetry::Rotate { axis, point, count } => Symmetry::Rotate {
                axis: unit(axis, "rotation axis")?,
                point: finite(point, "rotation point")?,
                count: count_ok(count)?,
            },
            Symmetry::Translate { displacement, count } => {
                unit(displacement, "translation displacement")?;
                Symmetry::Translate {
                    displacement,
                    count: count_ok(count)?,
                }
            }
        })
    }

    /// Number of instances including the generator.
    pub fn count(&self) -> u32 {
        match self {
            Symmetry::Reflect { .. } => 2,
            Symmetry::Rotate { count, .. } | Symmetry::Translate { count, .. } => *count,
        }
    }

    /// `"reflect"`, `"rotate"` or `"translate"`: the `type` tag of the JSON format.
    pub fn kind_name(&self) -> &'static str {
        match self {
            Symmetry::Reflect { .. } => "reflect",
            Symmetry::Rotate { .. } => "rotate",
            Symmetry::Translate { .. } => "translate",
        }
    }

    /// The map taking the generator to instance `k` (0 = identity), as an orthogonal linear part
    /// and an offset: `x -> linear * x + offset`.
    pub fn instance_map(&self, k: u32) -> (Matrix3<f64>, Vec3) {
        match *self {
            Symmetry::Reflect { normal, point } => {
                if k.is_multiple_of(2) {
                    return (Matrix3::identity(), Vec3::zeros());
                }
                let h = Matrix3::identity() - normal * normal.transpose() * 2.0;
                (h, point - h * point)
            }
            Symmetry::Rotate { axis, point, count } => {
                let angle = std::f64::consts::TAU * k as f64 / count as f64;
                let r = *Rotation3::from_axis_angle(&Unit::new_unchecked(axis), angle).matrix();
                (r, point - r * point)
            }
            Symmetry::Translate { displacement, .. } => (Matrix3::identity(), displacement * k as f64),
        }
    }

    /// Instance `k` of a generator box.
    pub fn apply(&self, generator: &Obb, k: u32) -> Obb {
        if k == 0 {
            return *generator;
        }
        let (m, t) = self.instance_map(k);
        generator.transformed(&m, &t)
    }

    /// All instances of a generator box, the generator first.
    pub fn expand(&self, generator: &Obb) -> Vec<Obb> {
        (0..self.count()).map(|k| self.apply(generator, k)).collect()
    }

    /// The GRASS 8-vector. Translations store the centroid of the last copy of the generator,
    /// so they need the generator's center.
    pub fn to_grass(&self, generator_center: &Vec3) -> [f64; 8] {
        match *self {
            Symmetry::Reflect { normal, point } => [
                GRASS_REFLECT,
                normal.x,
                normal.y,
                normal.z,
                point.x,
                point.y,
                point.z,
                0.0,
            ],
            Symmetry::Rotate { axis, point, count } => [
                GRASS_ROTATE,
                axis.x,
                axis.y,
                axis.z,
                point.x,
                point.y,
                point.z,
                1.0 / count as f64,
            ],
            Symmetry::Translate { displacement, count } => {
                let end = generator_center + displacement * (count - 1) as f64;
                [
                    GRASS_TRANSLATE,
                    displacement.x,
                    displacement.y,
                    displacement.z,
                    end.x,
                    end.y,
                    end.z,
                    0.0,
                ]
            }
        }
    }

    /// Decodes a GRASS 8-vector (type within 0.15 of -1, 0 or 1, as GRASS's own decoder reads it).
    pub fn from_grass(p: &[f64; 8], generator_center: &Vec3) -> Result<Self> {
        if p.iter().any(|x| !x.is_finite()) {
            return Err(Error::invalid("symmetry", "a parameter is NaN or infinite"));
        }
        let dir = Vec3::new(p[1], p[2], p[3]);
        let point = Vec3::new(p[4], p[5], p[6]);
        let t = p[0];
        let sym = if (t - GRASS_ROTATE).abs() < 0.15 {
            if p[7] <= 0.0 {
                return Err(Error::invalid(
                    "symmetry",
                    format!("rotation has 1/count = {}", p[7]),
                ));
            }
            let count = (1.0 / p[7]).round();
            if count > MAX_INSTANCES as f64 {
                return Err(Error::invalid(
                    "symmetry",
                    format!("rotation has {count} instances"),
                ));
            }
            Symmetry::Rotate {
                axis: dir,
                point,
                count: count as u32,
            }
        } else if (t - GRASS_TRANSLATE).abs() < 0.15 {
            let step = dir.norm();
            if step < 1e-9 {
                return Err(Error::invalid(
                    "symmetry",
                    "translation displacement has zero length",
                ));
            }
            let steps = ((point - generator_center).norm() / step).round();
            if steps > MAX_INSTANCES as f64 {
                return Err(Error::invalid(
                    "symmetry",
                    format!("translation has {steps} steps"),
                ));
            }
            Symmetry::Translate {
                displacement: dir,
                count: steps as u32 + 1,
            }
        } else if (t - GRASS_REFLECT).abs() < 0.15 {
            Symmetry::Reflect { normal: dir, point }
        } else {
            return Err(Error::invalid("symmetry", format!("unknown symmetry type {t}")));
        };
        sym.validated()
    }

    /// The group after moving everything by the rigid/reflective map `x -> linear * x + offset`.
    pub fn transformed(&self, linear: &Matrix3<f64>, offset: &Vec3) -> Symmetry {
        match *self {
            Symmetry::Reflect { normal, point } => Symmetry::Reflect {
                normal: (linear * normal).normalize(),
                point: linear * point + offset,
            },
            Symmetry::Rotate { axis, point, count } => Symmetry::Rotate {
                axis: (linear * axis).normalize(),
                point: linear * point + offset,
                count,
            },
            Symmetry::Translate { displacement, count } => Symmetry::Translate {
                displacement: linear * displacement,
                count,
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn gen() -> Obb {
        Obb::axis_aligned(Vec3::new(0.4, 0.1, 0.2), Vec3::new(0.1, 0.5, 0.1))
    }

    #[test]
    fn reflection_mirrors_center() {
        let s = Symmetry::Reflect {
            normal: Vec3::x(),
            point: Vec3::zeros(),
        };
        let inst = s.expand(&gen());
        assert_eq!(inst.len(), 2);
        assert!((inst[1].center - Vec3::new(-0.4, 0.1, 0.2)).norm() < 1e-12);
        assert!((inst[1].lengths - gen().lengths).norm() < 1e-12);
    }

    #[test]
    fn rotation_spreads_instances_evenly() {
        let s = Symmetry::Rotate {
            axis: Vec3::y(),
            point: Vec3::zeros(),
            count: 4,
        };
        let inst = s.expand(&gen());
        let r = (0.4f64 * 0.4 + 0.2 * 0.2).sqrt();
        for (k, o) in inst.iter().enumerate() {
            assert!(
                ((o.center.x.powi(2) + o.center.z.powi(2)).sqrt() - r).abs() < 1e-12,
                "{k}"
            );
            assert!((o.center.y - 0.1).abs() < 1e-12);
        }
        // Opposite instances are point-symmetric about the axis.
        assert!((inst[0].center.xz() + inst[2].center.xz()).norm() < 1e-12);
    }

    #[test]
    fn grass_round_trip() {
        let c = gen().center;
        for s in [
            Symmetry::Reflect {
                normal: Vec3::z(),
                point: Vec3::new(0.0, 0.0, 0.5),
            },
            Symmetry::Rotate {
                axis: Vec3::y(),
                point: Vec3::new(0.1, 0.0, 0.0),
                count: 5,
            },
            Symmetry::Translate {
                displacement: Vec3::new(0.0, 0.0, -0.25),
                count: 3,
            },
        ] {
            let p = s.to_grass(&c);
            let back = Symmetry::from_grass(&p, &c).unwrap();
            assert_eq!(back.count(), s.count());
            for k in 0..s.count() {
                assert!(back.apply(&gen(), k).max_param_diff(&s.apply(&gen(), k)) < 1e-12);
            }
        }
    }

    #[test]
    fn rejects_bad_grass_vectors() {
        let c = Vec3::zeros();
        assert!(Symmetry::from_grass(&[0.5, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0], &c).is_err());
        assert!(Symmetry::from_grass(&[1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0], &c).is_err());
        assert!(Symmetry::from_grass(&[-1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0], &c).is_err());
        assert!(Symmetry::from_grass(&[-1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0], &c).is_err());
        assert!(Symmetry::from_grass(&[1.0, f64::NAN, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0], &c).is_err());
    }
}
