//! Views and the orthographic camera.
//!
//! Shapes are y-up. GRASS chairs face +x (their backs sit at -x; checked on the dataset) and
//! are wide along z; [`Front`] turns the views for data that faces another way.

use crate::geom::Vec3;

/// Which horizontal direction the front of the shape faces.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Front {
    /// Faces +x, as GRASS chairs do (the default).
    #[default]
    PlusX,
    /// Faces +z.
    PlusZ,
    /// Faces -x.
    MinusX,
    /// Faces -z.
    MinusZ,
}

impl Front {
    /// Azimuth of the front direction, in degrees from +x towards +z.
    fn azimuth(self) -> f64 {
        match self {
            Front::PlusX => 0.0,
            Front::PlusZ => 90.0,
            Front::MinusX => 180.0,
            Front::MinusZ => 270.0,
        }
    }

    /// Parses `+x`, `x`, `-x`, `+z`, `z`, `-z`.
    pub fn parse(s: &str) -> Option<Front> {
        match s.trim().to_ascii_lowercase().as_str() {
            "+x" | "x" => Some(Front::PlusX),
            "-x" => Some(Front::MinusX),
            "+z" | "z" => Some(Front::PlusZ),
            "-z" => Some(Front::MinusZ),
            _ => None,
        }
    }
}

/// A direction to look at the shape from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum View {
    /// From front-right-above: shows the seat, back and legs of a chair at once.
    ThreeQuarter,
    /// Straight at the front, level (the shape's right appears on the left).
    Front,
    /// From the shape's right.
    Side,
    /// From above, front at the bottom.
    Top,
    /// Azimuth (degrees from the front towards the shape's right) and elevation (degrees up).
    Custom {
        /// Degrees from the front towards the shape's right; any value.
        azimuth: f64,
        /// Degrees above the horizon; clamped to -90..=90.
        elevation: f64,
    },
}

impl View {
    /// The first `n` of: 3/4, front, side, top.
    pub fn standard(n: usize) -> Vec<View> {
        [View::ThreeQuarter, View::Front, View::Side, View::Top]
            .into_iter()
            .take(n)
            .collect()
    }

    /// Short label for panel captions: `3/4`, `front`, `side`, `top` or `az A el E`.
    pub fn name(&self) -> String {
        match self {
            View::ThreeQuarter => "3/4".into(),
            View::Front => "front".into(),
            View::Side => "side".into(),
            View::Top => "top".into(),
            View::Custom { azimuth, elevation } => format!("az {azimuth:.0} el {elevation:.0}"),
        }
    }

    /// Azimuth and elevation in degrees.
    pub fn angles(&self) -> (f64, f64) {
        match *self {
            View::ThreeQuarter => (35.0, 25.0),
            View::Front => (0.0, 0.0),
            View::Side => (90.0, 0.0),
            View::Top => (0.0, 90.0),
            View::Custom { azimuth, elevation } => (azimuth, elevation.clamp(-90.0, 90.0)),
        }
    }
}

/// An orthographic camera: screen `right` and `up` and the direction `toward` the viewer
/// (a right-handed frame). Depth grows toward the viewer.
#[derive(Debug, Clone, Copy)]
pub struct Camera {
    /// Unit world direction of screen x; always horizontal.
    pub right: Vec3,
    /// Unit world direction of screen y.
    pub up: Vec3,
    /// Unit world direction from the shape toward the viewer.
    pub toward: Vec3,
}

impl Camera {
    /// The camera for `view` of a shape whose front faces `front`.
    pub fn new(view: View, front: Front) -> Camera {
        let (az, el) = view.angles();
        let az = (az + front.azimuth()).to_radians();
        let el = el.to_radians();
        let toward = Vec3::new(el.cos() * az.cos(), el.sin(), el.cos() * az.sin());
        // Horizontal and independent of elevation, so the top view needs no special case.
        let right = Vec3::new(az.sin(), 0.0, -az.cos());
        let up = toward.cross(&right);
        Camera { right, up, toward }
    }

    /// Screen x, screen y (up) and depth (toward the viewer) of a point.
    pub fn project(&self, p: &Vec3) -> [f64; 3] {
        [p.dot(&self.right), p.dot(&self.up), p.dot(&self.toward)]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frames_are_right_handed_and_oriented() {
        for v in View::standard(4) {
            let c = Camera::new(v, Front::PlusX);
            assert!((c.right.cross(&c.up) - c.toward).norm() < 1e-12, "{v:?}");
            assert!((c.up.norm() - 1.0).abs() < 1e-12);
        }
        // Front view looks at the chair's front (+x); its right side (+z) appears on the left.
        let f = Camera::new(View::Front, Front::PlusX);
        assert!((f.toward - Vec3::x()).norm() < 1e-12);
        assert!(f.right.z < -0.99 && f.up.y > 0.99);
        // Top view: up on screen is the back (-x).
        let t = Camera::new(View::Top, Front::PlusX);
        assert!(t.toward.y > 0.99 && t.up.x < -0.99);
        // 3/4 view sees the front, the right side and the top.
        let q = Camera::new(View::ThreeQuarter, Front::PlusX);
        assert!(q.toward.x > 0.5 && q.toward.y > 0.3 && q.toward.z > 0.3);
        // Turning the front turns the view.
        let fz = Camera::new(View::Front, Front::MinusZ);
        assert!((fz.toward + Vec3::z()).norm() < 1e-12);
    }
}
