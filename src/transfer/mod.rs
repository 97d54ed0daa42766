//! Geometry transfer: real part meshes follow their boxes from the sources into the composed
//! shape (paper, "Synthesizing fine-grained shape geometry").

pub mod docking;
pub mod retrieval;

pub use docking::{dock, dock_mesh_files, DockingOptions, DockingReport};
pub use retrieval::{retrieve_meshes, PartDatabase, RetrievalOptions, RetrievalReport};

use crate::error::{Error, Result};
use crate::geom::{Mesh, Vec3};
use crate::io::export::load_part_mesh;
use crate::io::obj::write_obj;
use crate::structure::Shape;
use std::collections::HashMap;
use std::path::{Path, PathBuf};

/// A source shape, the folder its mesh paths are relative to, and the rotation the composition
/// applied to it (its meshes turn with it).
pub struct SourceGeometry<'a> {
    /// The source as loaded, before placement; composed parts find it by id (provenance).
    pub shape: &'a Shape,
    /// Folder its mesh paths are relative to; `None`: the paths are used as they are.
    pub folder: Option<&'a Path>,
    /// Rotation (local to world) the composition applied to the source; identity when none.
    pub rotation: nalgebra::Matrix3<f64>,
}

/// What mesh transfer did.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct TransferReport {
    /// Parts whose source mesh was mapped onto their output box.
    pub transferred: usize,
    /// Parts drawn as boxes: synthesised, or their source had no mesh.
    pub boxes_only: usize,
    /// Mesh files written, one per transferred part.
    pub files: Vec<PathBuf>,
}

/// Maps every part's source mesh by the affine map from its source box to its composed box and
/// writes it to `out_dir/meshes/part_<i>.obj`; the shape's `mesh` fields then point there
/// (relative to `out_dir`, where the composed shape file goes).
pub fn transfer_meshes(
    composed: &mut Shape,
    sources: &[SourceGeometry],
    out_dir: &Path,
) -> Result<TransferReport> {
    let by_id: HashMap<&str, &SourceGeometry> = sources.iter().map(|s| (s.shape.id.as_str(), s)).collect();
    let mut report = TransferReport::default();
    for (i, part) in composed.parts.iter_mut().enumerate() {
        part.mesh = None;
        let Some(prov) = &part.provenance else {
            report.boxes_only += 1;
            continue;
        };
        let Some(src) = by_id.get(prov.shape.as_str()) else {
            report.boxes_only += 1;
            continue;
        };
        let src_part = src.shape.parts.get(prov.part).ok_or_else(|| {
            Error::invalid(
                format!("part {i}"),
                format!("source {} has no part {}", prov.shape, prov.part),
            )
        })?;
        let Some(rel) = &src_part.mesh else {
            report.boxes_only += 1;
            continue;
        };
        let path = src
            .folder
            .map(|f| f.join(rel))
            .unwrap_or_else(|| PathBuf::from(rel));
        let mesh: Mesh = load_part_mesh(&path)?;
        // The composed box is written with the axis labels nearest the source box's axes as
        // the source was turned, so the mesh turns with its source and is not re-labelled.
        let reference = src_part.obb.transformed(&src.rotation, &Vec3::zeros());
        let target = part.obb.relabeled_like(&reference);
        let moved = mesh.transformed(&src_part.obb.affine_to(&target));
        let name = format!("meshes/part_{i}.obj");
        let file = out_dir.join(&name);
        write_obj(&file, &moved)?;
        part.mesh = Some(name);
        report.transferred += 1;
        report.files.push(file);
    }
    Ok(report)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geom::{Obb, Vec3};
    use crate::structure::{Part, Provenance};

    #[test]
    fn meshes_follow_their_boxes() {
        let dir = tempfile::tempdir().unwrap();
        let src_box = Obb::axis_aligned(Vec3::new(1.0, 0.0, 0.0), Vec3::new(2.0, 1.0, 1.0));
        // A mesh spanning the box corner to corner.
        let corners = src_box.corners();
        let mesh = Mesh::new(vec![corners[0], corners[7], corners[3]], vec![[0, 1, 2]]).unwrap();
        write_obj(dir.path().join("src/leg.obj"), &mesh).unwrap();
        let mut part = Part::from_obb(src_box);
        part.mesh = Some("leg.obj".into());
        let source = Shape::new("a", vec![part], None);
        // The output box is the source box moved, scaled and written with relabelled axes.
        let out_box = Obb::from_frame(
            Vec3::new(0.0, 5.0, 0.0),
            Vec3::new(0.5, 4.0, 0.5),
            Vec3::y(),
            Vec3::z(),
        );
        let mut out = Part::from_obb(out_box);
        out.provenance = Some(Provenance {
            shape: "a".into(),
            part: 0,
        });
        let synth = Part::from_obb(out_box);
        let mut composed = Shape::new("c", vec![out, synth], None);
        let src_dir = dir.path().join("src");
        let report = transfer_meshes(
            &mut composed,
            &[SourceGeometry {
                shape: &source,
                folder: Some(&src_dir),
                rotation: nalgebra::Matrix3::identity(),
            }],
            &dir.path().join("out"),
        )
        .unwrap();
        assert_eq!((report.transferred, report.boxes_only), (1, 1));
        let moved = load_part_mesh(
            &dir.path()
                .join("out")
                .join(composed.parts[0].mesh.as_ref().unwrap()),
        )
        .unwrap();
        // Corner to corner again: the mesh's bounds are the output box's bounds.
        let (lo, hi) = moved.bounds().unwrap();
        let (blo, bhi) = out_box.aabb();
        assert!((lo - blo).norm() < 1e-9 && (hi - bhi).norm() < 1e-9, "{lo} {hi}");
        // Axes are matched by direction, not by length: the source's x side (2) takes the
        // output's x side (0.5), its z side the output's z side (4).
        assert!(((hi - lo).x - 0.5).abs() < 1e-9 && ((hi - lo).z - 4.0).abs() < 1e-9);
        let (mlo, mhi) = mesh.bounds().unwrap();
        assert!(((mhi - mlo).x - 2.0).abs() < 1e-9);
        assert!(composed.parts[1].mesh.is_none());
    }

    #[test]
    fn a_turned_source_turns_its_meshes() {
        let dir = tempfile::tempdir().unwrap();
        // A long, thin box along x and a mesh triangle near its +x end only.
        let src_box = Obb::axis_aligned(Vec3::zeros(), Vec3::new(2.0, 0.5, 0.5));
        let tip = vec![
            Vec3::new(0.9, 0.0, 0.0),
            Vec3::new(0.8, 0.2, 0.0),
            Vec3::new(0.8, 0.0, 0.2),
        ];
        let mesh = Mesh::new(tip.clone(), vec![[0, 1, 2]]).unwrap();
        write_obj(dir.path().join("src/bar.obj"), &mesh).unwrap();
        let mut part = Part::from_obb(src_box);
        part.mesh = Some("bar.obj".into());
        let source = Shape::new("a", vec![part], None);
        // The source was turned a quarter about y (x -> -z) and composition kept the box.
        let r = *nalgebra::Rotation3::from_axis_angle(&Vec3::y_axis(), std::f64::consts::FRAC_PI_2).matrix();
        let mut out = Part::from_obb(src_box.transformed(&r, &Vec3::zeros()));
        out.provenance = Some(Provenance {
            shape: "a".into(),
            part: 0,
        });
        let mut composed = Shape::new("c", vec![out], None);
        let src_dir = dir.path().join("src");
        transfer_meshes(
            &mut composed,
            &[SourceGeometry {
                shape: &source,
                folder: Some(&src_dir),
                rotation: r,
            }],
            &dir.path().join("out"),
        )
        .unwrap();
        let moved = load_part_mesh(
            &dir.path()
                .join("out")
                .join(composed.parts[0].mesh.as_ref().unwrap()),
        )
        .unwrap();
        // The tip went where the turn takes it (the far -z end), not to the +z end a relabelled
        // box would map it to.
        for (v, w) in moved.positions.iter().zip(&tip) {
            assert!((v - r * w).norm() < 1e-9, "{v} vs {}", r * w);
        }
    }
}
