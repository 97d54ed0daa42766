//! Stanford PLY reader (ASCII, binary little- and big-endian, through the `ply-rs-bw` crate):
//! labelled point clouds for `scores complete --scan`, and segmented meshes for
//! `scores import ply` (one part per label).
//!
//! Vertices need `x`, `y`, `z`; a label is the first present of [`LABEL_NAMES`] on the face
//! (preferred) or vertex element, any integer type or an integral float. Faces are
//! `vertex_indices` (or `vertex_index`) lists, fan-triangulated. A mesh without labels is
//! split by vertex colour (`red`, `green`, `blue`) when it has colours: so `scores export x.ply`
//! output reads back one part per distinct part colour (parts sharing a colour merge), and a
//! mesh with neither is one part.

use super::dataset::safe_id;
use super::obj::{prepare_shape, sub_mesh, write_file_dataset, PartMesh, PreparedShape};
use super::{ImportOptions, ImportReport};
use crate::error::{read_file, Error, Result};
use crate::geom::obb::MAX_COORDINATE;
use crate::geom::{Mesh, Vec3};
use crate::structure::shape::MAX_PARTS;
use crate::structure::Provenance;
use ply_rs_bw::parser::{Parser, Reader};
use ply_rs_bw::ply::{Property, PropertyAccess, PropertyAccessResult};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Property names read as a part label, in order of preference.
pub const LABEL_NAMES: [&str; 5] = ["label", "segment", "scalar_label", "part", "class"];
/// Most vertices (or points) read from one file.
pub const MAX_VERTICES: usize = 20_000_000;
/// Most faces read from one file.
pub const MAX_FACES: usize = 40_000_000;

/// A PLY mesh or point cloud as read.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PlyMesh {
    /// Vertex positions.
    pub positions: Vec<Vec3>,
    /// Triangles (polygons fan-triangulated); empty for a point cloud.
    pub triangles: Vec<[u32; 3]>,
    /// Label of each vertex, when the vertex element has a label property.
    pub vertex_labels: Option<Vec<u32>>,
    /// Label of each triangle (its polygon's), when the face element has a label property.
    pub face_labels: Option<Vec<u32>>,
    /// Colour of each vertex, when the vertices have `red`, `green`, `blue`.
    pub colors: Option<Vec<[u8; 3]>>,
}

/// One element as the parser fills it; properties we do not use are ignored.
#[derive(Default)]
struct Elem {
    xyz: [Option<f64>; 3],
    label: Option<(usize, f64)>,
    rgb: [Option<u8>; 3],
    indices: Option<Vec<u32>>,
    bad: Option<String>,
}

fn scalar(p: &Property) -> Option<f64> {
    Some(match *p {
        Property::Char(v) => v.into(),
        Property::UChar(v) => v.into(),
        Property::Short(v) => v.into(),
        Property::UShort(v) => v.into(),
        Property::Int(v) => v.into(),
        Property::UInt(v) => v.into(),
        Property::Float(v) => v.into(),
        Property::Double(v) => v,
        _ => return None,
    })
}

impl PropertyAccess for Elem {
    fn new() -> Self {
        Elem::default()
    }

    fn set_property(&mut self, name: &str, p: Property) -> PropertyAccessResult {
        let k = match name {
            "x" => Some(0),
            "y" => Some(1),
            "z" => Some(2),
            _ => None,
        };
        if let Some(k) = k {
            self.xyz[k] = scalar(&p);
        } else if let Some(rank) = LABEL_NAMES.iter().position(|n| *n == name) {
            if let Some(v) = scalar(&p) {
                if self.label.is_none_or(|(r, _)| rank < r) {
                    self.label = Some((rank, v));
                }
            }
        } else if let Some(k) = ["red", "green", "blue"].iter().position(|n| *n == name) {
            self.rgb[k] = p.to_u8_color_lossy();
        } else if name == "vertex_indices" || name == "vertex_index" {
            match p.to_u32_list() {
                Some(v) => self.indices = Some(v),
                None => self.bad = Some(format!("{name} must be a list of non-negative integers")),
            }
        } else {
            return PropertyAccessResult::Ignored;
        }
        PropertyAccessResult::Set
    }
}

/// A label value as an integer; `None` unless it is integral, non-negative and fits `u32`.
fn label_of(v: f64) -> Option<u32> {
    (v.is_finite() && v >= 0.0 && v <= f64::from(u32::MAX) && v.fract() == 0.0).then_some(v as u32)
}

/// Reads a PLY file (mesh or point cloud).
pub fn read_mesh(path: impl AsRef<Path>) -> Result<PlyMesh> {
    let path = path.as_ref();
    parse_ply(&read_file(path)?, path)
}

/// Parses PLY bytes; `path` names the source in errors.
pub fn parse_ply(bytes: &[u8], path: &Path) -> Result<PlyMesh> {
    let err = |place: &str, m: String| Error::parse(path, place.to_string(), m);
    let mut reader = Reader::new(bytes);
    let parser = Parser::<Elem>::new();
    let header = parser
        .read_header(&mut reader)
        .map_err(|e| err("header", format!("not a valid PLY header: {e}")))?;
    let has = |el: &str, names: &[&str]| {
        header
            .elements
            .get(el)
            .is_some_and(|d| names.iter().any(|n| d.properties.contains_key(*n)))
    };
    let vdef = header
        .elements
        .get("vertex")
        .ok_or_else(|| err("header", "has no vertex element".into()))?;
    for axis in ["x", "y", "z"] {
        if !vdef.properties.contains_key(axis) {
            return Err(err("header", format!("vertex element has no {axis} property")));
        }
    }
    let n_faces = header.elements.get("face").map_or(0, |d| d.count);
    if vdef.count > MAX_VERTICES || n_faces > MAX_FACES {
        return Err(err(
            "header",
            format!(
                "{} vertices and {n_faces} faces exceed the limits ({MAX_VERTICES}, {MAX_FACES})",
                vdef.count
            ),
        ));
    }
    let mut out = PlyMesh::default();
    let vertex_labelled = has("vertex", &LABEL_NAMES);
    let face_labelled = has("face", &LABEL_NAMES);
    let coloured = has("vertex", &["red"]) && has("vertex", &["green"]) && has("vertex", &["blue"]);
    // Elements come in header order; read up to the last one we need.
    let last = header
        .elements
        .keys()
        .rposition(|k| k == "vertex" || k == "face")
        .unwrap_or(0);
    for (name, def) in header.elements.iter().take(last + 1) {
        let elems = parser
            .read_payload_for_element(&mut reader, def, &header)
            .map_err(|e| err(&format!("element {name}"), format!("cannot read the data: {e}")))?;
        if elems.len() != def.count {
            return Err(err(
                &format!("element {name}"),
                format!("the file ends after {} of {} items", elems.len(), def.count),
            ));
        }
        match name.as_str() {
            "vertex" => {
                let mut labels = Vec::new();
                let mut colors = Vec::new();
                for (i, e) in elems.iter().enumerate() {
                    let place = format!("vertex {i}");
                    let [Some(x), Some(y), Some(z)] = e.xyz else {
                        return Err(err(&place, "x, y and z must be numbers".into()));
                    };
                    let v = Vec3::new(x, y, z);
                    if v.iter().any(|c| !c.is_finite() || c.abs() > MAX_COORDINATE) {
                        return Err(err(
                            &place,
                            format!("coordinates {v:?} must be finite and at most {MAX_COORDINATE:e}"),
                        ));
                    }
                    out.positions.push(v);
                    if vertex_labelled {
                        labels.push(vertex_label(e, &place, &err)?);
                    }
                    if coloured {
                        colors.push(e.rgb.map(|c| c.unwrap_or(0)));
                    }
                }
                out.vertex_labels = vertex_labelled.then_some(labels);
                out.colors = coloured.then_some(colors);
            }
            "face" => {
                let n = out.positions.len();
                let mut labels = Vec::new();
                for (i, e) in elems.iter().enumerate() {
                    let place = format!("face {i}");
                    if let Some(m) = &e.bad {
                        return Err(err(&place, m.clone()));
                    }
                    let idx = e
                        .indices
                        .as_deref()
                        .ok_or_else(|| err(&place, "has no vertex_indices list".into()))?;
                    if let Some(bad) = idx.iter().find(|&&k| k as usize >= n) {
                        return Err(err(
                            &place,
                            format!("vertex index {bad} is out of range ({n} vertices)"),
                        ));
                    }
                    if idx.len() < 3 {
                        continue; // points and edges carry no area
                    }
                    let label = if face_labelled {
                        Some(vertex_label(e, &place, &err)?)
                    } else {
                        None
                    };
                    for k in 1..idx.len() - 1 {
                        out.triangles.push([idx[0], idx[k], idx[k + 1]]);
                        labels.extend(label);
                    }
                    if out.triangles.len() > MAX_FACES {
                        return Err(err(&place, format!("more than {MAX_FACES} triangles")));
                    }
                }
                out.face_labels = face_labelled.then_some(labels);
            }
            _ => {}
        }
    }
    Ok(out)
}

fn vertex_label(e: &Elem, place: &str, err: &dyn Fn(&str, String) -> Error) -> Result<u32> {
    let (_, v) = e
        .label
        .ok_or_else(|| err(place, "the label is not a number".into()))?;
    label_of(v).ok_or_else(|| err(place, format!("label {v} is not a non-negative integer")))
}

/// Reads a labelled point cloud: the vertices and their labels (faces, if any, are ignored).
pub fn read_labelled_points(path: impl AsRef<Path>) -> Result<(Vec<Vec3>, Vec<u32>)> {
    let path = path.as_ref();
    let m = read_mesh(path)?;
    let labels = m.vertex_labels.ok_or_else(|| {
        Error::invalid(
            path.display().to_string(),
            format!(
                "the vertices have no label property (one of {})",
                LABEL_NAMES.join(", ")
            ),
        )
    })?;
    if m.positions.is_empty() {
        return Err(Error::invalid(path.display().to_string(), "has no points"));
    }
    Ok((m.positions, labels))
}

/// Splits a mesh into parts, in order of label: by face label, else by the label of each
/// triangle's first vertex, else by its first vertex's colour, else one part. Names are
/// `label<N>`, `rgb<RRGGBB>` or `mesh`.
pub fn segments(m: &PlyMesh) -> Vec<(String, Mesh)> {
    let mut groups: BTreeMap<(u32, [u8; 3]), Vec<[u32; 3]>> = BTreeMap::new();
    for (t, tri) in m.triangles.iter().enumerate() {
        let v = tri[0] as usize;
        let key = if let Some(l) = m.face_labels.as_ref().and_then(|l| l.get(t)) {
            (*l, [0; 3])
        } else if let Some(l) = m.vertex_labels.as_ref().and_then(|l| l.get(v)) {
            (*l, [0; 3])
        } else if let Some(c) = m.colors.as_ref().and_then(|c| c.get(v)) {
            (0, *c)
        } else {
            (0, [0; 3])
        };
        groups.entry(key).or_default().push(*tri);
    }
    let labelled = m.face_labels.is_some() || m.vertex_labels.is_some();
    groups
        .into_iter()
        .map(|((l, [r, g, b]), tris)| {
            let name = if labelled {
                format!("label{l}")
            } else if m.colors.is_some() {
                format!("rgb{r:02x}{g:02x}{b:02x}")
            } else {
                "mesh".to_string()
            };
            (name, sub_mesh(&m.positions, &tris))
        })
        .collect()
}

/// Imports PLY meshes (one part per label, see [`segments`]): `input` is one `.ply` file or a
/// folder of them (not recursive). One shape per file, id = file stem, category from
/// `opts.category`. Unreadable files are listed in `index.skipped`.
pub fn import(input: &Path, out: &Path, opts: &ImportOptions) -> Result<ImportReport> {
    let results = ply_files(input)?
        .into_iter()
        .map(|f| {
            let r = import_file(&f, opts);
            (f, r)
        })
        .collect();
    write_file_dataset(
        input,
        out,
        "ply",
        opts,
        results,
        Vec::new(),
        &|files, ok, skipped, _| format!("{files} PLY files: {ok} shapes imported, {skipped} skipped"),
    )
}

fn import_file(file: &Path, opts: &ImportOptions) -> Result<PreparedShape> {
    let stem = file.file_stem().and_then(|s| s.to_str()).unwrap_or("shape");
    let id = safe_id(stem);
    let m = read_mesh(file)?;
    if m.triangles.is_empty() {
        return Err(Error::invalid(
            file.display().to_string(),
            "the file has no faces",
        ));
    }
    let segs = segments(&m);
    if segs.len() > MAX_PARTS {
        return Err(Error::invalid(
            file.display().to_string(),
            format!("{} labels exceed {MAX_PARTS} parts", segs.len()),
        ));
    }
    let parts = segs
        .into_iter()
        .enumerate()
        .map(|(k, (label, mesh))| PartMesh {
            label: Some(label),
            mesh,
            provenance: Some(Provenance {
                shape: id.clone(),
                part: k,
            }),
        })
        .collect();
    prepare_shape(&id, opts.category.clone(), parts).map_err(|e| e.in_file(file))
}

fn ply_files(input: &Path) -> Result<Vec<PathBuf>> {
    let meta = std::fs::metadata(input).map_err(|e| Error::io(input, e))?;
    if meta.is_file() {
        return Ok(vec![input.to_path_buf()]);
    }
    let mut files: Vec<PathBuf> = std::fs::read_dir(input)
        .map_err(|e| Error::io(input, e))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.is_file() && p.extension().is_some_and(|x| x.eq_ignore_ascii_case("ply")))
        .collect();
    files.sort();
    if files.is_empty() {
        return Err(Error::invalid(
            input.display().to_string(),
            "the folder holds no .ply files",
        ));
    }
    Ok(files)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(s: &[u8]) -> Result<PlyMesh> {
        parse_ply(s, Path::new("t.ply"))
    }

    #[test]
    fn reads_face_labels_and_splits_by_them() {
        let m = parse(
            b"ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\n\
property float z\nelement face 2\nproperty list uchar int vertex_indices\nproperty int segment\n\
end_header\n0 0 0\n1 0 0\n1 1 0\n0 1 1\n3 0 1 2 7\n3 0 2 3 2\n",
        )
        .unwrap();
        assert_eq!(m.face_labels, Some(vec![7, 2]));
        let s = segments(&m);
        assert_eq!(
            s.iter().map(|(n, _)| n.as_str()).collect::<Vec<_>>(),
            ["label2", "label7"]
        );
        assert_eq!(s[0].1.positions[2], Vec3::new(0.0, 1.0, 1.0));
    }

    #[test]
    fn bad_input_is_an_error() {
        for (text, want) in [
            (&b"nonsense"[..], "header"),
            (b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nend_header\n1\n", "no y"),
            (
                b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\n\
property float label\nend_header\n0 0 0 1.5\n",
                "1.5",
            ),
            (
                b"ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\nproperty float z\n\
end_header\n0 0 0\n",
                "vertex",
            ),
        ] {
            let e = parse(text).unwrap_err().to_string();
            assert!(e.contains("t.ply") && e.contains(want), "{e}");
        }
    }
}
