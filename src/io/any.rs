//! Reading a shape from any file format we read, chosen by the file's extension and content
//! (what `scores eval` and other commands taking "any shape" use):
//!
//! | extension | read as |
//! |---|---|
//! | `.json` | our shape file (it has a `format` field), else a StructureNet hierarchy |
//! | `.glb`, `.gltf` | glTF: ours rebuilt exactly, others one part per mesh node ([`super::glb`]) |
//! | `.obj` | a segmented OBJ, one part per group or object |
//! | `.ply` | a PLY mesh, one part per face or vertex label ([`super::ply::segments`]) |
//!
//! Mesh formats keep their part meshes in memory ([`AnyShape::meshes`]); boxes are fitted to
//! them and the hierarchy built as the importers do.

use super::obj::{prepare_shape, read_obj, PartMesh};
use crate::error::{read_text, Error, Result};
use crate::geom::Mesh;
use crate::structure::Shape;
use std::path::Path;

/// Extensions [`load_any`] reads.
pub const SHAPE_EXTENSIONS: &[&str] = &["json", "glb", "gltf", "obj", "ply"];

/// A shape read by [`load_any`], with the part meshes a mesh format carried.
#[derive(Debug, Clone)]
pub struct AnyShape {
    /// The shape; part mesh paths only where they are files beside it (our shape JSON).
    pub shape: Shape,
    /// Each part's own mesh in shape coordinates, by part index, for mesh formats (glTF, OBJ,
    /// PLY); `None` for box formats.
    pub meshes: Option<Vec<Option<Mesh>>>,
}

fn extension(path: &Path) -> Option<String> {
    path.extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase)
}

/// Whether [`load_any`] reads files with this path's extension.
pub fn reads_shape_format(path: &Path) -> bool {
    extension(path).is_some_and(|e| SHAPE_EXTENSIONS.contains(&e.as_str()))
}

fn stem(path: &Path) -> String {
    super::dataset::safe_id(path.file_stem().and_then(|s| s.to_str()).unwrap_or("shape"))
}

/// Parts fitted to in-memory meshes, as the mesh importers make them.
fn from_meshes(path: &Path, parts: Vec<(Option<String>, Mesh)>) -> Result<AnyShape> {
    let meshes: Vec<Option<Mesh>> = parts.iter().map(|(_, m)| Some(m.clone())).collect();
    let parts = parts
        .into_iter()
        .map(|(label, mesh)| PartMesh {
            label,
            mesh,
            provenance: None,
        })
        .collect();
    let mut shape = prepare_shape(&stem(path), None, parts)
        .map_err(|e| e.in_file(path))?
        .shape;
    for p in &mut shape.parts {
        p.mesh = None;
    }
    Ok(AnyShape {
        shape,
        meshes: Some(meshes),
    })
}

/// Reads a shape from any format in the table of the module docs.
pub fn load_any(path: &Path) -> Result<AnyShape> {
    match extension(path).as_deref() {
        Some("json") => {
            let text = read_text(path)?;
            let value: serde_json::Value = serde_json::from_str(&text).map_err(|e| {
                Error::parse(
                    path,
                    format!("line {} column {}", e.line(), e.column()),
                    e.to_string(),
                )
            })?;
            let structurenet = value.get("format").is_none()
                && (value.get("children").is_some() || value.get("box").is_some());
            let shape = if structurenet {
                super::structurenet::from_structurenet(&text, path)?
            } else {
                super::json::shape_from_str(&text, path)?
            };
            Ok(AnyShape { shape, meshes: None })
        }
        Some("glb" | "gltf") => {
            let g = super::glb::read_gltf(path)?;
            let mut shape = g.shape;
            for p in &mut shape.parts {
                p.mesh = None;
            }
            Ok(AnyShape {
                shape,
                meshes: Some(g.meshes),
            })
        }
        Some("obj") => {
            let groups = read_obj(path)?;
            from_meshes(
                path,
                groups
                    .into_iter()
                    .filter(|g| !g.mesh.triangles.is_empty())
                    .map(|g| (Some(g.name), g.mesh))
                    .collect(),
            )
        }
        Some("ply") => {
            let m = super::ply::read_mesh(path)?;
            from_meshes(
                path,
                super::ply::segments(&m)
                    .into_iter()
                    .filter(|(_, mesh)| !mesh.triangles.is_empty())
                    .map(|(label, mesh)| (Some(label), mesh))
                    .collect(),
            )
        }
        _ => Err(Error::invalid(
            path.display().to_string(),
            format!(
                "cannot read this file as a shape: the name must end in {}",
                SHAPE_EXTENSIONS
                    .iter()
                    .map(|e| format!(".{e}"))
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
        )),
    }
}

/// [`load_any`] without the in-memory meshes.
pub fn load_any_shape(path: &Path) -> Result<Shape> {
    Ok(load_any(path)?.shape)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::structure::synthetic::chair;

    #[test]
    fn every_format_reads_back_the_same_parts() {
        let dir = tempfile::tempdir().unwrap();
        let shape = chair(false).to_shape("c");
        let ours = dir.path().join("c.json");
        super::super::save_shape(&shape, &ours).unwrap();
        let sn = dir.path().join("sn.json");
        super::super::structurenet::save_structurenet(&shape, &sn).unwrap();
        let glb = dir.path().join("c.glb");
        let obj = dir.path().join("c.obj");
        let opts = super::super::export::ExportOptions {
            mtl: false,
            ..Default::default()
        };
        for out in [&glb, &obj] {
            super::super::export::export_shape(&shape, None, out, &opts).unwrap();
        }
        let boxes = shape.placed_boxes().len();
        for (path, exact) in [(&ours, true), (&sn, true), (&glb, true), (&obj, false)] {
            let s = load_any(path).unwrap();
            assert_eq!(s.shape.placed_boxes().len(), boxes, "{}", path.display());
            if exact {
                for (a, b) in s.shape.parts.iter().zip(&shape.parts) {
                    assert!(a.obb.max_param_diff(&b.obb) < 1e-6, "{}", path.display());
                }
            } else {
                // Mesh formats: one part per exported instance, boxes fitted to the cuboids.
                assert!(s.meshes.as_ref().is_some_and(|m| m.len() == boxes));
                let vol: f64 = s.shape.parts.iter().map(|p| p.obb.volume()).sum();
                let truth: f64 = shape.placed_boxes().iter().map(|b| b.obb.volume()).sum();
                assert!((vol - truth).abs() < 0.02 * truth, "{vol} vs {truth}");
            }
        }
        let e = load_any(&dir.path().join("c.txt")).unwrap_err().to_string();
        assert!(e.contains("c.txt") && e.contains(".glb"), "{e}");
    }
}
