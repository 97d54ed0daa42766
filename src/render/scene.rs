//! What to draw for one shape: coloured triangles in shape coordinates (boxes or part meshes)
//! and wireframe lines, before any camera is chosen.

use crate::error::Result;
use crate::geom::Vec3;
use crate::io::export::{placed_parts, Rgb};
use crate::structure::Shape;
use std::path::Path;

/// Which geometry stands for the parts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Geometry {
    /// Part meshes where parts have them, boxes elsewhere.
    #[default]
    Auto,
    /// Boxes only, even where parts have meshes.
    Boxes,
    /// Part meshes plus every box as a wireframe.
    Both,
}

/// A triangle with its flat colour. `outline` marks box faces, whose first two edges are box
/// edges (see [`crate::io::export::box_mesh`]); `closed` marks triangles of closed outward
/// surfaces, which may be culled when they face away.
#[derive(Debug, Clone)]
pub struct SceneTriangle {
    /// Corners in shape coordinates.
    pub p: [Vec3; 3],
    /// Unit face normal from the winding (zero for a degenerate triangle).
    pub normal: Vec3,
    /// Unshaded colour.
    pub color: Rgb,
    /// Whether the first two edges are box edges to outline.
    pub outline: bool,
    /// Whether the triangle belongs to a closed outward surface (may be back-face culled).
    pub closed: bool,
    /// Position of the part instance in drawing order; breaks depth ties between coplanar faces.
    pub layer: u32,
}

/// A wireframe segment (box edges under [`Geometry::Both`]), drawn over surfaces it lies on.
#[derive(Debug, Clone)]
pub struct SceneLine {
    /// One end, in shape coordinates.
    pub a: Vec3,
    /// The other end, in shape coordinates.
    pub b: Vec3,
    /// Line colour.
    pub color: Rgb,
}

/// Everything drawn for one shape, in shape coordinates; the same for every view.
#[derive(Debug, Clone, Default)]
pub struct Scene {
    /// Filled triangles, part by part in drawing order.
    pub triangles: Vec<SceneTriangle>,
    /// Wireframe segments (empty unless the geometry is [`Geometry::Both`]).
    pub lines: Vec<SceneLine>,
}

/// A colour moved `amount` of the way to white.
pub fn lighten(c: Rgb, amount: f64) -> Rgb {
    c.map(|v| (v as f64 + (255.0 - v as f64) * amount).round() as u8)
}

/// A colour scaled toward black.
pub fn darken(c: Rgb, factor: f64) -> Rgb {
    c.map(|v| (v as f64 * factor).round() as u8)
}

/// How much lighter implied symmetry copies are drawn than the part itself.
pub const IMPLIED_LIGHTEN: f64 = 0.3;

impl Scene {
    /// The scene of one shape. `colors` are by part index (missing ones grey).
    pub fn build(shape: &Shape, folder: Option<&Path>, colors: &[Rgb], geometry: Geometry) -> Result<Scene> {
        let parts = placed_parts(shape, folder, geometry != Geometry::Boxes)?;
        let mut scene = Scene::default();
        for (layer, p) in parts.iter().enumerate() {
            let base = colors
                .get(p.instance.part)
                .copied()
                .unwrap_or(crate::io::export::DEFAULT_COLOR);
            let color = if p.instance.implied() {
                lighten(base, IMPLIED_LIGHTEN)
            } else {
                base
            };
            let m = &p.mesh;
            scene
                .triangles
                .extend(m.triangles.iter().enumerate().map(|(t, tri)| {
                    let n = m.face_normal(t);
                    let len = n.norm();
                    SceneTriangle {
                        p: tri.map(|i| m.positions[i as usize]),
                        normal: if len > 0.0 { n / len } else { Vec3::zeros() },
                        color,
                        outline: !p.from_mesh,
                        closed: !p.from_mesh,
                        layer: layer as u32,
                    }
                }));
            if geometry == Geometry::Both {
                let c = p.instance.obb.corners();
                for i in 0..8usize {
                    for k in 0..3 {
                        let j = i | (1 << k);
                        if j != i {
                            scene.lines.push(SceneLine {
                                a: c[i],
                                b: c[j],
                                color: darken(base, 0.55),
                            });
                        }
                    }
                }
            }
        }
        Ok(scene)
    }

    /// Every point that must be in the picture.
    pub fn points(&self) -> impl Iterator<Item = &Vec3> {
        self.triangles
            .iter()
            .flat_map(|t| t.p.iter())
            .chain(self.lines.iter().flat_map(|l| [&l.a, &l.b]))
    }
}
