//! A shape's geometry as placed triangle meshes: one per part instance, symmetry copies included.
//!
//! Exporters and the renderer share this so that a picture and an exported file always show the
//! same triangles.

use super::part_mesh::load_part_mesh;
use crate::error::{Error, Result};
use crate::geom::{Mesh, Obb};
use crate::structure::Shape;
use std::collections::HashMap;
use std::path::Path;

pub use crate::structure::shape::Instance;

/// Every part instance of a shape, in the order of [`Shape::placed_boxes`] (same boxes, same
/// part and instance numbers), with the exact symmetry map of each copy ([`Shape::instances`]).
pub fn instances(shape: &Shape) -> Vec<Instance> {
    shape.instances()
}

/// The closed 12-triangle cuboid of a box, faces wound outwards.
///
/// Corner `i` is [`Obb::corners`]`[i]`. Faces come as consecutive triangle pairs `(a, b, c)`,
/// `(c, d, a)` of the quad `a b c d`, so in every triangle the edge from its third vertex back to
/// its first is the quad diagonal; the other two edges are box edges (the renderer outlines them).
pub fn box_mesh(obb: &Obb) -> Mesh {
    let mut triangles = Vec::with_capacity(12);
    for k in 0..3 {
        let (u, v) = ((k + 1) % 3, (k + 2) % 3);
        for plus in [false, true] {
            let corner = |su: bool, sv: bool| -> u32 {
                (u32::from(plus) << k) | (u32::from(su) << u) | (u32::from(sv) << v)
            };
            // Counter-clockwise seen from outside: (u, v, k) is right-handed.
            let mut quad = [
                corner(false, false),
                corner(true, false),
                corner(true, true),
                corner(false, true),
            ];
            if !plus {
                quad.reverse();
            }
            let [a, b, c, d] = quad;
            triangles.push([a, b, c]);
            triangles.push([c, d, a]);
        }
    }
    Mesh {
        positions: obb.corners().to_vec(),
        triangles,
    }
}

/// One part instance with its triangles in shape coordinates.
#[derive(Debug, Clone)]
pub struct PlacedPart {
    /// Which part and which copy of it this is, with its placement.
    pub instance: Instance,
    /// The triangles, in shape coordinates.
    pub mesh: Mesh,
    /// Whether `mesh` is the part's own mesh (placed) rather than its box.
    pub from_mesh: bool,
}

/// Gathers the triangles of every part instance. Parts with a mesh file (relative to `folder`,
/// the shape file's folder) use it when `use_meshes` is set; the others, and every part when it
/// is not, use their box. Each mesh file is read once and placed for every copy.
pub fn placed_parts(shape: &Shape, folder: Option<&Path>, use_meshes: bool) -> Result<Vec<PlacedPart>> {
    shape.validate()?;
    let mut loaded: HashMap<usize, Mesh> = HashMap::new();
    let mut out = Vec::new();
    for inst in instances(shape) {
        let part = &shape.parts[inst.part];
        let mesh_file = part.mesh.as_deref().filter(|_| use_meshes);
        let Some(file) = mesh_file else {
            out.push(PlacedPart {
                instance: inst,
                mesh: box_mesh(&inst.obb),
                from_mesh: false,
            });
            continue;
        };
        if let std::collections::hash_map::Entry::Vacant(slot) = loaded.entry(inst.part) {
            let Some(folder) = folder else {
                return Err(Error::invalid(
                    format!("shape {} part {}", shape.id, inst.part),
                    format!("has mesh {file:?} but the shape file's folder is not known"),
                ));
            };
            let path = folder.join(file);
            let mesh = load_part_mesh(&path).map_err(|e| match e {
                Error::Io { source, .. } => Error::invalid(
                    format!("shape {} part {}", shape.id, inst.part),
                    format!("cannot read its mesh {}: {source}", path.display()),
                ),
                other => other,
            })?;
            slot.insert(mesh);
        }
        let mesh = &loaded[&inst.part];
        let placed = if inst.implied() {
            mesh.transformed(&inst.transform())
        } else {
            mesh.clone()
        };
        out.push(PlacedPart {
            instance: inst,
            mesh: placed,
            from_mesh: true,
        });
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geom::{Symmetry, Vec3};
    use crate::structure::Part;
    use crate::structure::{Hierarchy, Node};
    use nalgebra::Rotation3;

    fn legs_shape() -> Shape {
        let leg = Obb::axis_aligned(Vec3::new(0.4, -0.3, 0.3), Vec3::new(0.05, 0.4, 0.05));
        let seat = Obb::axis_aligned(Vec3::zeros(), Vec3::new(1.0, 0.1, 1.0));
        let rx = Symmetry::Reflect {
            normal: Vec3::x(),
            point: Vec3::zeros(),
        };
        let rot = Symmetry::Rotate {
            axis: Vec3::y(),
            point: Vec3::new(0.1, 0.0, 0.0),
            count: 3,
        };
        let h = Hierarchy {
            root: 4,
            nodes: vec![
                Node::Leaf { part: 0 },
                Node::Sym {
                    child: 0,
                    symmetry: rx,
                    copies: vec![],
                },
                Node::Sym {
                    child: 1,
                    symmetry: rot,
                    copies: vec![],
                },
                Node::Leaf { part: 1 },
                Node::Adj { left: 2, right: 3 },
            ],
        };
        Shape::new("t", vec![Part::from_obb(leg), Part::from_obb(seat)], Some(h))
    }

    #[test]
    fn instances_match_placed_boxes() {
        let s = legs_shape();
        let inst = instances(&s);
        let placed = s.placed_boxes();
        assert_eq!(inst.len(), 7);
        assert_eq!(inst.len(), placed.len());
        for (i, p) in inst.iter().zip(&placed) {
            assert_eq!((i.part, i.instance), (p.part, p.instance));
            assert!(i.obb.max_param_diff(&p.obb) < 1e-12);
            // The map takes the part's own box corners onto the instance's corners (as a set).
            let own = s.parts[i.part].obb;
            for c in own.corners() {
                let q = i.linear * c + i.offset;
                assert!(p.obb.corners().iter().any(|d| (d - q).norm() < 1e-9), "{q}");
            }
        }
        // Mirrored copies keep a mirror map (det -1), rotated ones a rotation.
        let dets: Vec<i32> = inst
            .iter()
            .map(|i| i.linear.determinant().round() as i32)
            .collect();
        assert_eq!(dets, vec![1, -1, 1, -1, 1, -1, 1]);
    }

    #[test]
    fn box_mesh_is_closed_and_outward() {
        let r = Rotation3::from_euler_angles(0.2, 0.7, -0.4);
        let o = Obb::from_frame(
            Vec3::new(1.0, 2.0, 3.0),
            Vec3::new(0.5, 1.0, 2.0),
            r * Vec3::x(),
            r * Vec3::y(),
        );
        let m = box_mesh(&o);
        assert_eq!(m.triangles.len(), 12);
        assert!((m.area() - 2.0 * (0.5 + 1.0 + 2.0)).abs() < 1e-12);
        // Outward: every face normal points away from the center.
        for t in 0..12 {
            let c = m.triangles[t]
                .iter()
                .map(|&i| m.positions[i as usize])
                .sum::<Vec3>()
                / 3.0;
            assert!(m.face_normal(t).dot(&(c - o.center)) > 0.0, "face {t}");
        }
        // Signed volume (divergence theorem) equals the box volume.
        let vol: f64 = m
            .triangles
            .iter()
            .map(|t| {
                let [a, b, c] = t.map(|i| m.positions[i as usize]);
                a.dot(&b.cross(&c)) / 6.0
            })
            .sum();
        assert!((vol - o.volume()).abs() < 1e-12);
        // Third-to-first edges are face diagonals, the others box edges.
        for t in &m.triangles {
            let [a, b, c] = t.map(|i| m.positions[i as usize]);
            let edge_lengths = [0.5, 1.0, 2.0];
            let is_edge = |d: f64| edge_lengths.iter().any(|l| (l - d).abs() < 1e-12);
            assert!(is_edge((b - a).norm()) && is_edge((c - b).norm()));
            assert!(!is_edge((a - c).norm()));
        }
    }

    #[test]
    fn missing_mesh_is_named() {
        let mut s = legs_shape();
        s.parts[1].mesh = Some("nowhere/seat.obj".into());
        let dir = tempfile::tempdir().unwrap();
        let err = placed_parts(&s, Some(dir.path()), true).unwrap_err().to_string();
        assert!(err.contains("part 1") && err.contains("seat.obj"), "{err}");
        let err = placed_parts(&s, None, true).unwrap_err().to_string();
        assert!(err.contains("folder"), "{err}");
        // Boxes only: no mesh needed.
        assert_eq!(placed_parts(&s, None, false).unwrap().len(), 7);
    }

    #[test]
    fn mesh_copies_are_placed_by_symmetry() {
        let dir = tempfile::tempdir().unwrap();
        // A leg mesh that is not mirror-symmetric: one tetrahedron corner sticks out to +x.
        std::fs::write(
            dir.path().join("leg.obj"),
            "v 0.4 -0.5 0.3\nv 0.45 -0.1 0.3\nv 0.4 -0.1 0.35\nv 0.4 -0.1 0.25\nf 1 2 3\nf 1 3 4\n",
        )
        .unwrap();
        let mut s = legs_shape();
        s.parts[0].mesh = Some("leg.obj".into());
        let placed = placed_parts(&s, Some(dir.path()), true).unwrap();
        assert!(placed[0].from_mesh && !placed[6].from_mesh);
        // Mirror copy: x negated, winding swapped.
        let m1 = &placed[1].mesh;
        assert!((m1.positions[1] - Vec3::new(-0.45, -0.1, 0.3)).norm() < 1e-12);
        assert_eq!(m1.triangles[0], [0, 2, 1]);
        assert_eq!(placed[6].mesh.triangles.len(), 12);
    }
}
