//! Oriented bounding boxes with the GRASS 12-parameter encoding.

use crate::error::{Error, Result};
use nalgebra::{Matrix3, Matrix4, Point3, Rotation3, Vector3};
use serde::{Deserialize, Serialize};

/// A 3D point or direction in shape units (`f64`).
pub type Vec3 = Vector3<f64>;

/// Smallest edge length a box may have (in shape units); anything below is degenerate.
pub const MIN_LENGTH: f64 = 1e-9;
/// How far from unit length / orthogonal the given axes may be before a box is rejected.
pub const AXIS_TOLERANCE: f64 = 1e-3;

/// An oriented box: `center`, full edge `lengths` along three orthonormal `axes`
/// (right-handed: `axes[2] = axes[0] x axes[1]`).
///
/// GRASS encoding (12 numbers): center (3), lengths (3), axis 1 (3), axis 2 (3).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "ObbRepr", into = "ObbRepr")]
pub struct Obb {
    /// Centre of the box, in world coordinates.
    pub center: Vec3,
    /// Full edge lengths along `axes[0]`, `axes[1]` and `axes[2]` (not half lengths).
    pub lengths: Vec3,
    /// Unit edge directions, orthonormal and right-handed; set directly, nothing checks them.
    pub axes: [Vec3; 3],
}

/// File representation of an [`Obb`]: the third axis is implied.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct ObbRepr {
    center: [f64; 3],
    lengths: [f64; 3],
    axis1: [f64; 3],
    axis2: [f64; 3],
}

impl TryFrom<ObbRepr> for Obb {
    type Error = Error;
    fn try_from(r: ObbRepr) -> Result<Self> {
        Obb::new(r.center.into(), r.lengths.into(), r.axis1.into(), r.axis2.into())
    }
}

impl From<Obb> for ObbRepr {
    fn from(o: Obb) -> Self {
        ObbRepr {
            center: o.center.into(),
            lengths: o.lengths.into(),
            axis1: o.axes[0].into(),
            axis2: o.axes[1].into(),
        }
    }
}

/// Largest centre coordinate or length a box read from a file may have: far beyond any shape
/// in any unit, and small enough that squared distances and the contact queries stay exact.
pub const MAX_COORDINATE: f64 = 1e6;

impl Obb {
    /// Builds a box, checking the numbers: finite, positive lengths, axes of (near) unit length
    /// and (near) orthogonal. Axes within tolerance are re-orthonormalised, exactly preserving
    /// axes that already are orthonormal.
    pub fn new(center: Vec3, lengths: Vec3, axis1: Vec3, axis2: Vec3) -> Result<Self> {
        let all = center
            .iter()
            .chain(lengths.iter())
            .chain(axis1.iter())
            .chain(axis2.iter());
        if all.clone().any(|v| !v.is_finite()) {
            return Err(Error::invalid("box", "a parameter is NaN or infinite"));
        }
        if center
            .iter()
            .chain(lengths.iter())
            .any(|v| v.abs() > MAX_COORDINATE)
        {
            return Err(Error::invalid(
                "box",
                format!("a centre coordinate or length exceeds {MAX_COORDINATE:e} (shapes must be in sensible units)"),
            ));
        }
        if lengths.iter().any(|&l| l < MIN_LENGTH) {
            return Err(Error::invalid(
                "box",
                format!(
                    "degenerate box: lengths {:?} must all be positive",
                    lengths.as_slice()
                ),
            ));
        }
        for (name, a) in [("axis 1", axis1), ("axis 2", axis2)] {
            let n = a.norm();
            if (n - 1.0).abs() > AXIS_TOLERANCE {
                return Err(Error::invalid("box", format!("{name} has length {n}, not 1")));
            }
        }
        let dot = axis1.dot(&axis2);
        if dot.abs() > AXIS_TOLERANCE {
            return Err(Error::invalid(
                "box",
                format!("axes 1 and 2 are not orthogonal (dot product {dot})"),
            ));
        }
        Ok(Self::from_frame(center, lengths, axis1, axis2))
    }

    /// Builds a box from a frame that is already known to be valid, orthonormalising it
    /// (Gram-Schmidt; a frame already orthonormal to 1e-12 is kept as given).
    pub fn from_frame(center: Vec3, lengths: Vec3, axis1: Vec3, axis2: Vec3) -> Self {
        const EXACT: f64 = 1e-12;
        let orthonormal = (axis1.norm() - 1.0).abs() < EXACT
            && (axis2.norm() - 1.0).abs() < EXACT
            && axis1.dot(&axis2).abs() < EXACT;
        // Keeping given axes bit-for-bit makes file round trips exact.
        let (a1, a2) = if orthonormal {
            (axis1, axis2)
        } else {
            let a1 = axis1.normalize();
            (a1, (axis2 - a1 * a1.dot(&axis2)).normalize())
        };
        let a3 = a1.cross(&a2);
        Obb {
            center,
            lengths,
            axes: [a1, a2, a3],
        }
    }

    /// An axis-aligned box.
    pub fn axis_aligned(center: Vec3, lengths: Vec3) -> Self {
        Obb {
            center,
            lengths,
            axes: [Vec3::x(), Vec3::y(), Vec3::z()],
        }
    }

    /// Decodes the GRASS 12-vector: center, lengths, axis 1, axis 2.
    pub fn from_params(p: &[f64; 12]) -> Result<Self> {
        Obb::new(
            Vec3::new(p[0], p[1], p[2]),
            Vec3::new(p[3], p[4], p[5]),
            Vec3::new(p[6], p[7], p[8]),
            Vec3::new(p[9], p[10], p[11]),
        )
    }

    /// The GRASS 12-vector of this box.
    pub fn to_params(&self) -> [f64; 12] {
        let (c, l, a, b) = (self.center, self.lengths, self.axes[0], self.axes[1]);
        [c.x, c.y, c.z, l.x, l.y, l.z, a.x, a.y, a.z, b.x, b.y, b.z]
    }

    /// Rotation whose columns are the box axes (local to world).
    pub fn rotation(&self) -> Matrix3<f64> {
        Matrix3::from_columns(&self.axes)
    }

    /// Half the edge lengths: the distance from the centre to each face along its axis.
    pub fn half_lengths(&self) -> Vec3 {
        self.lengths * 0.5
    }

    /// Product of the three edge lengths, in cubed shape units.
    pub fn volume(&self) -> f64 {
        self.lengths.x * self.lengths.y * self.lengths.z
    }

    /// Length of the box diagonal.
    pub fn diagonal(&self) -> f64 {
        self.lengths.norm()
    }

    /// The 8 corners; corner `i` takes sign `-` or `+` on axis `k` from bit `k` of `i`.
    pub fn corners(&self) -> [Vec3; 8] {
        let h = self.half_lengths();
        std::array::from_fn(|i| {
            let mut p = self.center;
            for k in 0..3 {
                let s = if i >> k & 1 == 1 { 1.0 } else { -1.0 };
                p += self.axes[k] * (s * h[k]);
            }
            p
        })
    }

    /// Coordinates of a world point in the box frame (origin at the center, unscaled).
    pub fn to_local(&self, p: &Vec3) -> Vec3 {
        self.rotation().transpose() * (p - self.center)
    }

    /// World point of box-frame coordinates.
    pub fn to_world(&self, local: &Vec3) -> Vec3 {
        self.center + self.rotation() * local
    }

    /// Whether a point lies inside the box, grown by `eps` on every side.
    pub fn contains(&self, p: &Vec3, eps: f64) -> bool {
        let l = self.to_local(p);
        (0..3).all(|k| l[k].abs() <= self.lengths[k] * 0.5 + eps)
    }

    /// Homogeneous matrix mapping the unit cube [-0.5, 0.5]^3 onto this box.
    pub fn unit_cube_transform(&self) -> Matrix4<f64> {
        let m = self.rotation() * Matrix3::from_diagonal(&self.lengths);
        let mut t = m.to_homogeneous();
        t.fixed_view_mut::<3, 1>(0, 3).copy_from(&self.center);
        t
    }

    /// The affine map taking this box onto `target`: box-frame coordinates are scaled by the
    /// ratio of lengths and re-expressed in the target's frame. Part meshes follow their box
    /// with it.
    pub fn affine_to(&self, target: &Obb) -> Matrix4<f64> {
        let scale = Matrix3::from_diagonal(&target.lengths.component_div(&self.lengths));
        let linear = target.rotation() * scale * self.rotation().transpose();
        let translation = target.center - linear * self.center;
        let mut t = linear.to_homogeneous();
        t.fixed_view_mut::<3, 1>(0, 3).copy_from(&translation);
        t
    }

    /// The box after a rigid motion or reflection given by `linear` (orthogonal) and `offset`.
    /// Reflections flip an axis so the frame stays right-handed.
    pub fn transformed(&self, linear: &Matrix3<f64>, offset: &Vec3) -> Obb {
        let a1 = linear * self.axes[0];
        let a2 = linear * self.axes[1];
        Obb::from_frame(linear * self.center + offset, self.lengths, a1, a2)
    }

    /// The box rotated by `rotation` about `pivot`.
    pub fn rotated_about(&self, rotation: &Rotation3<f64>, pivot: &Vec3) -> Obb {
        let m = rotation.matrix();
        self.transformed(m, &(pivot - m * pivot))
    }

    /// The box moved by `offset`.
    pub fn translated(&self, offset: &Vec3) -> Obb {
        Obb {
            center: self.center + offset,
            ..*self
        }
    }

    /// Axis-aligned bounds of the box corners.
    pub fn aabb(&self) -> (Vec3, Vec3) {
        let h = self.half_lengths();
        let r = self.rotation().abs() * h;
        (self.center - r, self.center + r)
    }

    /// Largest absolute difference between the 12 parameters of two boxes.
    pub fn max_param_diff(&self, other: &Obb) -> f64 {
        self.to_params()
            .iter()
            .zip(other.to_params().iter())
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max)
    }

    /// How far apart two boxes are as point sets: the largest distance from a corner of one to
    /// the nearest corner of the other (symmetric). Zero for the same box written with flipped or
    /// permuted axes, unlike [`Obb::max_param_diff`].
    pub fn corner_distance(&self, other: &Obb) -> f64 {
        let (a, b) = (self.corners(), other.corners());
        let one_way = |x: &[Vec3; 8], y: &[Vec3; 8]| {
            x.iter()
                .map(|p| y.iter().map(|q| (p - q).norm()).fold(f64::INFINITY, f64::min))
                .fold(0.0, f64::max)
        };
        one_way(&a, &b).max(one_way(&b, &a))
    }

    /// The same box written with the axis order and signs closest to `reference`'s axes (one
    /// of the 24 right-handed labelings). Mapping a part's mesh from `reference` to a box
    /// must go through this, or a relabelled output box would rotate and stretch the mesh.
    pub fn relabeled_like(&self, reference: &Obb) -> Obb {
        let mut best = *self;
        let mut best_score = f64::NEG_INFINITY;
        for perm in [[0, 1, 2], [1, 2, 0], [2, 0, 1], [0, 2, 1], [2, 1, 0], [1, 0, 2]] {
            for signs in 0..4u8 {
                let s1 = if signs & 1 == 1 { -1.0 } else { 1.0 };
                let s2 = if signs & 2 == 2 { -1.0 } else { 1.0 };
                let a1 = self.axes[perm[0]] * s1;
                let a2 = self.axes[perm[1]] * s2;
                let a3 = a1.cross(&a2);
                let score =
                    a1.dot(&reference.axes[0]) + a2.dot(&reference.axes[1]) + a3.dot(&reference.axes[2]);
                if score > best_score {
                    best_score = score;
                    best = Obb {
                        center: self.center,
                        lengths: Vec3::new(
                            self.lengths[perm[0]],
                            self.lengths[perm[1]],
                            self.lengths[perm[2]],
                        ),
                        axes: [a1, a2, a3],
                    };
                }
            }
        }
        best
    }

    /// Point in `nalgebra::Point3` form, for APIs that want points.
    pub fn center_point(&self) -> Point3<f64> {
        Point3::from(self.center)
    }
}

/// Axis-aligned bounds of a set of boxes; `None` when there are none.
pub fn bounds_of<'a>(boxes: impl IntoIterator<Item = &'a Obb>) -> Option<(Vec3, Vec3)> {
    boxes
        .into_iter()
        .map(Obb::aabb)
        .reduce(|(lo, hi), (l, h)| (lo.inf(&l), hi.sup(&h)))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tilted() -> Obb {
        let r = Rotation3::from_euler_angles(0.3, -0.5, 1.1);
        Obb::from_frame(
            Vec3::new(1.0, 2.0, -0.5),
            Vec3::new(0.4, 1.2, 0.1),
            r * Vec3::x(),
            r * Vec3::y(),
        )
    }

    #[test]
    fn params_round_trip_exactly() {
        let p = [0.1, 0.2, 0.3, 0.5, 0.25, 0.125, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0];
        let o = Obb::from_params(&p).unwrap();
        assert_eq!(o.to_params(), p);
        assert_eq!(o.axes[2], Vec3::new(0.0, -1.0, 0.0));
    }

    #[test]
    fn rejects_bad_boxes() {
        let mut p = [0.0, 0.0, 0.0, 1.0, 1.0, 1.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0];
        assert!(Obb::from_params(&p).is_ok());
        p[3] = 0.0;
        assert!(Obb::from_params(&p)
            .unwrap_err()
            .to_string()
            .contains("degenerate"));
        p[3] = 1.0;
        p[0] = f64::NAN;
        assert!(Obb::from_params(&p).unwrap_err().to_string().contains("NaN"));
        p[0] = 0.0;
        p[10] = 0.0;
        assert!(Obb::from_params(&p).unwrap_err().to_string().contains("length 0"));
        p[9] = 0.6;
        p[10] = 0.8;
        assert!(Obb::from_params(&p)
            .unwrap_err()
            .to_string()
            .contains("orthogonal"));
    }

    #[test]
    fn corners_volume_and_containment() {
        let o = tilted();
        assert!((o.volume() - 0.048).abs() < 1e-12);
        let c = o.corners();
        let mean = c.iter().sum::<Vec3>() / 8.0;
        assert!((mean - o.center).norm() < 1e-12);
        // Opposite corners span the diagonal.
        assert!(((c[0] - c[7]).norm() - o.diagonal()).abs() < 1e-12);
        for p in c {
            assert!(o.contains(&p, 1e-9));
            assert!(!o.contains(&(o.center + (p - o.center) * 1.01), 0.0));
        }
    }

    #[test]
    fn affine_map_takes_corners_to_corners() {
        let a = tilted();
        let b = Obb::axis_aligned(Vec3::new(-3.0, 0.0, 1.0), Vec3::new(2.0, 0.5, 0.7));
        let m = a.affine_to(&b);
        for (pa, pb) in a.corners().iter().zip(b.corners().iter()) {
            let q = m.transform_point(&Point3::from(*pa));
            assert!((q.coords - pb).norm() < 1e-12, "{q} vs {pb}");
        }
        let cube = b.unit_cube_transform();
        let q = cube.transform_point(&Point3::new(0.5, 0.5, 0.5));
        assert!((q.coords - b.corners()[7]).norm() < 1e-12);
    }

    #[test]
    fn reflection_keeps_frame_right_handed() {
        let o = tilted();
        let mirror = Matrix3::from_diagonal(&Vec3::new(-1.0, 1.0, 1.0));
        let m = o.transformed(&mirror, &Vec3::zeros());
        assert!((m.axes[0].cross(&m.axes[1]) - m.axes[2]).norm() < 1e-12);
        assert!((m.center.x + o.center.x).abs() < 1e-12);
        let mirrored_back = m.transformed(&mirror, &Vec3::zeros());
        assert!(mirrored_back.corner_distance(&o) < 1e-12);
        assert!(m.corner_distance(&o) > 0.1);
        // Same set of corners, mirrored.
        for p in o.corners() {
            let q = mirror * p;
            assert!(m.corners().iter().any(|c| (c - q).norm() < 1e-9));
        }
    }

    #[test]
    fn relabeling_keeps_the_box_and_matches_axes() {
        let o = tilted();
        let r = Obb::from_frame(o.center, Vec3::new(1.2, 0.1, 0.4), -o.axes[1], o.axes[2]);
        assert!(r.corner_distance(&o) < 1e-12);
        let back = r.relabeled_like(&o);
        assert!(back.max_param_diff(&o) < 1e-12, "{back:?}");
        assert!(back.corner_distance(&o) < 1e-12);
    }

    #[test]
    fn aabb_bounds_corners() {
        let o = tilted();
        let (lo, hi) = o.aabb();
        for c in o.corners() {
            assert!(c.iter().zip(lo.iter()).all(|(a, b)| a >= &(b - 1e-12)));
            assert!(c.iter().zip(hi.iter()).all(|(a, b)| a <= &(b + 1e-12)));
        }
    }
}
