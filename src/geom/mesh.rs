//! Triangle meshes (part geometry).

use super::obb::Vec3;
use crate::error::{Error, Result};
use nalgebra::{Matrix4, Point3};

/// An indexed triangle mesh.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Mesh {
    /// Vertex positions, in shape units.
    pub positions: Vec<Vec3>,
    /// Vertex indices into `positions`, counter-clockwise seen from outside.
    pub triangles: Vec<[u32; 3]>,
}

impl Mesh {
    /// Builds a mesh, checking it with [`Mesh::validate`]; errors on a NaN or infinite
    /// coordinate or an index past the last vertex.
    pub fn new(positions: Vec<Vec3>, triangles: Vec<[u32; 3]>) -> Result<Self> {
        let m = Mesh { positions, triangles };
        m.validate()?;
        Ok(m)
    }

    /// Checks that every vertex is finite and every index points at a vertex.
    pub fn validate(&self) -> Result<()> {
        if let Some(i) = self
            .positions
            .iter()
            .position(|p| p.iter().any(|x| !x.is_finite()))
        {
            return Err(Error::invalid(
                format!("vertex {i}"),
                "coordinate is NaN or infinite",
            ));
        }
        let n = self.positions.len() as u32;
        for (f, t) in self.triangles.iter().enumerate() {
            if let Some(&bad) = t.iter().find(|&&v| v >= n) {
                return Err(Error::invalid(
                    format!("face {f}"),
                    format!("vertex index {bad} out of range (mesh has {n} vertices)"),
                ));
            }
        }
        Ok(())
    }

    /// Whether the mesh has no triangles (it may still have vertices).
    pub fn is_empty(&self) -> bool {
        self.triangles.is_empty()
    }

    /// The mesh with every vertex mapped by a homogeneous affine matrix.
    pub fn transformed(&self, m: &Matrix4<f64>) -> Mesh {
        let flip = m.fixed_view::<3, 3>(0, 0).determinant() < 0.0;
        Mesh {
            positions: self
                .positions
                .iter()
                .map(|p| m.transform_point(&Point3::from(*p)).coords)
                .collect(),
            // A mirror turns faces inside out: swap winding to keep normals outward.
            triangles: if flip {
                self.triangles.iter().map(|t| [t[0], t[2], t[1]]).collect()
            } else {
                self.triangles.clone()
            },
        }
    }

    /// Appends another mesh, offsetting its indices.
    pub fn append(&mut self, other: &Mesh) {
        let base = self.positions.len() as u32;
        self.positions.extend_from_slice(&other.positions);
        self.triangles.extend(
            other
                .triangles
                .iter()
                .map(|t| [t[0] + base, t[1] + base, t[2] + base]),
        );
    }

    /// Axis-aligned bounds; `None` for a mesh without vertices.
    pub fn bounds(&self) -> Option<(Vec3, Vec3)> {
        let mut it = self.positions.iter();
        let first = *it.next()?;
        Some(it.fold((first, first), |(lo, hi), p| (lo.inf(p), hi.sup(p))))
    }

    /// Area-weighted face normal of triangle `t` (not normalised; zero for degenerate faces).
    pub fn face_normal(&self, t: usize) -> Vec3 {
        let [a, b, c] = self.triangles[t].map(|i| self.positions[i as usize]);
        (b - a).cross(&(c - a))
    }

    /// Total surface area.
    pub fn area(&self) -> f64 {
        (0..self.triangles.len())
            .map(|t| self.face_normal(t).norm() * 0.5)
            .sum()
    }

    /// Keeps only the vertices used by the triangles, renumbering them.
    pub fn compacted(&self) -> Mesh {
        let mut map = vec![u32::MAX; self.positions.len()];
        let mut positions = Vec::new();
        let triangles = self
            .triangles
            .iter()
            .map(|t| {
                t.map(|v| {
                    let slot = &mut map[v as usize];
                    if *slot == u32::MAX {
                        *slot = positions.len() as u32;
                        positions.push(self.positions[v as usize]);
                    }
                    *slot
                })
            })
            .collect();
        Mesh { positions, triangles }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tri() -> Mesh {
        Mesh::new(
            vec![Vec3::zeros(), Vec3::x(), Vec3::y(), Vec3::z()],
            vec![[0, 1, 2]],
        )
        .unwrap()
    }

    #[test]
    fn validates_indices_and_values() {
        assert!(Mesh::new(vec![Vec3::zeros()], vec![[0, 0, 1]])
            .unwrap_err()
            .to_string()
            .contains("out of range"));
        assert!(Mesh::new(vec![Vec3::new(f64::NAN, 0.0, 0.0)], vec![]).is_err());
    }

    #[test]
    fn mirror_flips_winding() {
        let m = Matrix4::new_nonuniform_scaling(&Vec3::new(-1.0, 1.0, 1.0));
        let t = tri().transformed(&m);
        assert_eq!(t.triangles[0], [0, 2, 1]);
        // Normal still points +z after the mirror and the winding swap.
        assert!(t.face_normal(0).z > 0.0);
        assert!((tri().area() - 0.5).abs() < 1e-12);
    }

    #[test]
    fn compaction_drops_unused_vertices() {
        let c = tri().compacted();
        assert_eq!(c.positions.len(), 3);
        let mut a = tri();
        a.append(&tri());
        assert_eq!(a.triangles[1], [4, 5, 6]);
    }
}
