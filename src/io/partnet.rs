//! PartNet v0 (Mo et al. 2019): one folder per annotation, `<anno_id>/result_after_merging.json`
//! (a list holding the root node; nodes `{id, text, name, children, objs}`, leaves without
//! `children` list their mesh pieces in `objs`), the pieces in `<anno_id>/objs/<name>.obj`, and
//! `<anno_id>/meta.json` with `model_cat`.
//!
//! Mapping: parts are the leaves of the tree in depth-first order, each leaf's pieces merged
//! into one mesh written into the dataset (`shapes/<id>/part_K.obj`), labelled with the leaf's
//! `name`, its box fitted to the mesh ([`crate::geom::fit::fit_mesh`]), provenance
//! `(anno_id, K)`. The hierarchy comes from our builder over the part boxes (PartNet's tree is
//! n-ary and semantic, with no symmetry). Category: `model_cat` of `meta.json`, else the
//! root's `name`, in lower case (so `Chair` matches the GRASS `chair`).
//!
//! Split: PartNet's `<Category>.{train,val,test}.json` lists (`[{anno_id, ...}]`) from the folder
//! given to [`import_with_splits`], else from `train_val_test_split/` or
//! `stats/train_val_test_split/` inside the input folder when there is one. train -> train,
//! val and test -> test (held out); shapes in no list get the hash split.

use super::dataset::{safe_id, split_for, DatasetWriter, Split};
use super::obj::{prepare_shape, read_obj, write_prepared, PartMesh, PreparedShape};
use super::{ImportOptions, ImportReport};
use crate::error::{read_text, Error, Result};
use crate::geom::Mesh;
use crate::structure::shape::MAX_PARTS;
use crate::structure::Provenance;
use rayon::prelude::*;
use serde_json::Value;
use std::collections::{HashMap, HashSet};
use std::path::{Path, PathBuf};

/// Name of the merged hierarchy file in an annotation folder.
pub const RESULT_FILE: &str = "result_after_merging.json";
/// Name of the meta-information file in an annotation folder.
pub const META_FILE: &str = "meta.json";
/// Most nodes a hierarchy file may have.
const MAX_NODES: usize = 200_000;

/// One leaf of a PartNet tree: its name and mesh pieces.
#[derive(Debug, Clone, PartialEq)]
pub struct Leaf {
    /// The leaf's `name` (its part semantics, e.g. `leg`).
    pub name: String,
    /// The mesh pieces (`objs/<piece>.obj`).
    pub objs: Vec<String>,
}

/// A piece name must name a file in `objs/`: no separators, not `.` or `..`.
fn check_piece(name: &str) -> bool {
    !name.is_empty()
        && name != "."
        && name != ".."
        && !name
            .chars()
            .any(|c| c == '/' || c == '\\' || c == ':' || c.is_control())
}

/// The leaves of a `result_after_merging.json` text in depth-first order, and the root's name.
/// Walks the tree without recursion.
pub fn parse_result(text: &str, path: &Path) -> Result<(String, Vec<Leaf>)> {
    let value: Value = serde_json::from_str(text).map_err(|e| {
        Error::parse(
            path,
            format!("line {} column {}", e.line(), e.column()),
            format!("not valid JSON: {e}"),
        )
    })?;
    let root = match &value {
        Value::Array(a) if a.len() == 1 => &a[0],
        Value::Array(a) => {
            return Err(Error::parse(
                path,
                "top level",
                format!("expected a list holding the root node, found {} entries", a.len()),
            ))
        }
        v => v,
    };
    let name_of = |v: &Value, place: &str| -> Result<String> {
        match v.get("name") {
            Some(Value::String(s)) => Ok(s.clone()),
            _ => Err(Error::parse(path, place, "node has no string name")),
        }
    };
    let root_name = name_of(root, "root")?;
    let mut leaves = Vec::new();
    let mut stack: Vec<(&Value, String)> = vec![(root, "root".into())];
    let mut seen = 0usize;
    while let Some((v, place)) = stack.pop() {
        seen += 1;
        if seen > MAX_NODES {
            return Err(Error::parse(path, place, format!("more than {MAX_NODES} nodes")));
        }
        if !v.is_object() {
            return Err(Error::parse(path, &place, "a node must be a JSON object"));
        }
        match v.get("children") {
            Some(Value::Array(kids)) if !kids.is_empty() => {
                for (k, c) in kids.iter().enumerate().rev() {
                    stack.push((c, format!("{place}.children[{k}]")));
                }
            }
            Some(Value::Array(_)) | None | Some(Value::Null) => {
                let name = name_of(v, &place)?;
                let objs = match v.get("objs") {
                    Some(Value::Array(a)) if !a.is_empty() => a
                        .iter()
                        .map(|o| {
                            o.as_str()
                                .filter(|s| check_piece(s))
                                .map(str::to_string)
                                .ok_or_else(|| {
                                    Error::parse(
                                        path,
                                        format!("{place}.objs"),
                                        format!("{o} is not a mesh piece name (a file name in objs/)"),
                                    )
                                })
                        })
                        .collect::<Result<Vec<_>>>()?,
                    _ => return Err(Error::parse(path, &place, "a leaf has no objs list")),
                };
                if leaves.len() >= MAX_PARTS {
                    return Err(Error::parse(path, &place, format!("more than {MAX_PARTS} parts")));
                }
                leaves.push(Leaf { name, objs });
            }
            Some(_) => return Err(Error::parse(path, &place, "children must be a list")),
        }
    }
    Ok((root_name, leaves))
}

/// `model_cat` of a `meta.json`, if the file exists and names one.
fn model_cat(dir: &Path) -> Result<Option<String>> {
    let path = dir.join(META_FILE);
    if !path.is_file() {
        return Ok(None);
    }
    let v: Value = serde_json::from_str(&read_text(&path)?)
        .map_err(|e| Error::parse(&path, format!("line {}", e.line()), e.to_string()))?;
    Ok(v.get("model_cat").and_then(Value::as_str).map(str::to_string))
}

/// Reads one annotation folder into a shape ready to be written (id = folder name).
fn read_annotation(dir: &Path, id: &str) -> Result<PreparedShape> {
    let file = dir.join(RESULT_FILE);
    let (root_name, leaves) = parse_result(&read_text(&file)?, &file)?;
    let category = model_cat(dir)?.unwrap_or(root_name).trim().to_lowercase();
    let mut parts = Vec::with_capacity(leaves.len());
    for (k, leaf) in leaves.iter().enumerate() {
        let mut mesh = Mesh::default();
        for piece in &leaf.objs {
            let f = dir.join("objs").join(format!("{piece}.obj"));
            for g in read_obj(&f)? {
                mesh.append(&g.mesh);
            }
        }
        if mesh.triangles.is_empty() {
            return Err(Error::invalid(
                file.display().to_string(),
                format!(
                    "leaf {k} ({}) has no faces in its pieces {:?}",
                    leaf.name, leaf.objs
                ),
            ));
        }
        parts.push(PartMesh {
            label: Some(leaf.name.clone()),
            mesh,
            provenance: Some(Provenance {
                shape: id.to_string(),
                part: k,
            }),
        });
    }
    prepare_shape(id, Some(category).filter(|c| !c.is_empty()), parts)
}

/// The official split lists in `dir`: every `<Category>.{train,val,test}.json`.
pub fn read_split_lists(dir: &Path) -> Result<HashMap<String, Split>> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(|e| Error::io(dir, e))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.is_file())
        .collect();
    files.sort();
    let mut map = HashMap::new();
    for f in files {
        let name = f.file_name().and_then(|n| n.to_str()).unwrap_or_default();
        let split = if name.ends_with(".train.json") {
            Split::Train
        } else if name.ends_with(".val.json") || name.ends_with(".test.json") {
            Split::Test
        } else {
            continue;
        };
        let v: Value = serde_json::from_str(&read_text(&f)?)
            .map_err(|e| Error::parse(&f, format!("line {}", e.line()), e.to_string()))?;
        let list = v
            .as_array()
            .ok_or_else(|| Error::parse(&f, "top level", "expected a list of {anno_id, ...}"))?;
        for (k, item) in list.iter().enumerate() {
            let id = match item.get("anno_id") {
                Some(Value::String(s)) => s.clone(),
                Some(Value::Number(n)) => n.to_string(),
                _ => return Err(Error::parse(&f, format!("entry {k}"), "has no anno_id")),
            };
            map.entry(id).or_insert(split);
        }
    }
    Ok(map)
}

/// Where the split lists are: the given folder, else one inside the input.
fn split_dir(input: &Path, splits: Option<&Path>) -> Result<Option<PathBuf>> {
    if let Some(s) = splits {
        if !s.is_dir() {
            return Err(Error::invalid(
                s.display().to_string(),
                "the split folder does not exist",
            ));
        }
        return Ok(Some(s.to_path_buf()));
    }
    Ok(["train_val_test_split", "stats/train_val_test_split"]
        .iter()
        .map(|d| input.join(d))
        .find(|d| d.is_dir()))
}

/// [`import_with_splits`] with the split lists found inside `input` (if any).
pub fn import(input: &Path, out: &Path, opts: &ImportOptions) -> Result<ImportReport> {
    import_with_splits(input, out, opts, None)
}

/// Imports PartNet annotation folders (`input/<anno_id>/result_after_merging.json`, or `input`
/// itself being one) into a dataset folder `out`; see the module docs for the mapping and the
/// split. Annotations that cannot be read are listed in the index's `skipped`.
pub fn import_with_splits(
    input: &Path,
    out: &Path,
    opts: &ImportOptions,
    splits: Option<&Path>,
) -> Result<ImportReport> {
    if !input.is_dir() {
        return Err(Error::invalid(
            input.display().to_string(),
            "is not a folder (expected PartNet's data/ folder of <anno_id>/ folders)",
        ));
    }
    let dirs: Vec<PathBuf> = if input.join(RESULT_FILE).is_file() {
        vec![input.to_path_buf()]
    } else {
        let mut d: Vec<PathBuf> = std::fs::read_dir(input)
            .map_err(|e| Error::io(input, e))?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.join(RESULT_FILE).is_file())
            .collect();
        d.sort();
        d
    };
    if dirs.is_empty() {
        return Err(Error::invalid(
            input.display().to_string(),
            format!("holds no <anno_id>/{RESULT_FILE}"),
        ));
    }
    let split_folder = split_dir(input, splits)?;
    let official = match &split_folder {
        Some(d) => read_split_lists(d)?,
        None => HashMap::new(),
    };
    let results: Vec<(String, Result<PreparedShape>)> = dirs
        .par_iter()
        .map(|d| {
            let raw = d.file_name().and_then(|n| n.to_str()).unwrap_or("shape");
            let id = safe_id(raw);
            let r = read_annotation(d, &id);
            (raw.to_string(), r)
        })
        .collect();
    let rule = match &split_folder {
        Some(d) => format!(
            "PartNet's lists in {} (train -> train, val and test -> test); annotations in none: \
             hash of the id (seed {}, test fraction {})",
            d.display(),
            opts.seed,
            opts.test_fraction
        ),
        None => format!(
            "hash of the anno_id (seed {}), test fraction {}",
            opts.seed, opts.test_fraction
        ),
    };
    let mut w = DatasetWriter::create(
        out,
        "partnet",
        &input.display().to_string(),
        &rule,
        opts.overwrite,
    )?;
    let mut skipped: Vec<(String, String)> = Vec::new();
    let mut seen = HashSet::new();
    let (mut parts, mut unlisted) = (0usize, 0usize);
    for (raw, r) in results {
        let p = match r {
            Ok(p) => p,
            Err(e) => {
                skipped.push((raw, e.to_string()));
                continue;
            }
        };
        if let Some(want) = &opts.category {
            if p.shape
                .category
                .as_deref()
                .is_none_or(|c| !c.eq_ignore_ascii_case(want))
            {
                skipped.push((raw, format!("category {:?} is not {want:?}", p.shape.category)));
                continue;
            }
        }
        if !seen.insert(p.shape.id.clone()) {
            skipped.push((
                raw,
                format!("shape id {:?} is used by an earlier folder", p.shape.id),
            ));
            continue;
        }
        let split = match official.get(&raw) {
            Some(s) => *s,
            None => {
                unlisted += 1;
                split_for(p.shape.id.as_bytes(), opts.seed, opts.test_fraction)
            }
        };
        parts += p.shape.parts.len();
        write_prepared(&mut w, &p, split)?;
    }
    if seen.is_empty() {
        let why: Vec<String> = skipped.iter().take(3).map(|(_, r)| r.clone()).collect();
        return Err(Error::invalid(
            input.display().to_string(),
            format!("no annotation could be imported: {}", why.join("; ")),
        ));
    }
    for (s, r) in &skipped {
        w.skip(s.clone(), r.clone());
    }
    let mut notes = vec![format!(
        "{} PartNet annotations: {} shapes with {parts} parts imported, {} skipped",
        dirs.len(),
        seen.len(),
        skipped.len()
    )];
    if split_folder.is_some() && unlisted > 0 {
        notes.push(format!("{unlisted} shapes are in no split list (hash split)"));
    }
    notes.extend(skipped.iter().map(|(s, r)| format!("skipped {s}: {r}")));
    Ok(ImportReport {
        index: w.finish()?,
        notes,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geom::Vec3;
    use crate::io::DatasetIndex;
    use std::fmt::Write as _;

    /// OBJ text of an axis-aligned cuboid.
    fn cube(c: [f64; 3], l: [f64; 3]) -> String {
        let mut s = String::new();
        for i in 0..8 {
            let p: Vec<f64> = (0..3)
                .map(|k| c[k] + if i >> k & 1 == 1 { 0.5 } else { -0.5 } * l[k])
                .collect();
            let _ = writeln!(s, "v {} {} {}", p[0], p[1], p[2]);
        }
        for f in [
            [1, 3, 4, 2],
            [5, 6, 8, 7],
            [1, 2, 6, 5],
            [3, 7, 8, 4],
            [1, 5, 7, 3],
            [2, 4, 8, 6],
        ] {
            let _ = writeln!(s, "f {} {} {} {}", f[0], f[1], f[2], f[3]);
        }
        s
    }

    /// A chair annotation: seat (one piece), a back of two pieces, two legs.
    fn write_chair(dir: &Path, with_meta: bool) {
        let objs = dir.join("objs");
        std::fs::create_dir_all(&objs).unwrap();
        std::fs::write(objs.join("new-0.obj"), cube([0.0, 0.0, 0.0], [1.0, 0.1, 1.0])).unwrap();
        std::fs::write(objs.join("new-1.obj"), cube([0.0, 0.5, -0.45], [1.0, 0.5, 0.1])).unwrap();
        std::fs::write(
            objs.join("original-2.obj"),
            cube([0.0, 1.0, -0.45], [1.0, 0.5, 0.1]),
        )
        .unwrap();
        std::fs::write(objs.join("new-3.obj"), cube([0.4, -0.3, 0.0], [0.05, 0.5, 0.05])).unwrap();
        std::fs::write(objs.join("new-4.obj"), cube([-0.4, -0.3, 0.0], [0.05, 0.5, 0.05])).unwrap();
        let tree = r#"[{"id": 0, "text": "Chair", "name": "chair", "objs": ["new-0"], "children": [
            {"id": 1, "text": "Chair Seat", "name": "chair_seat", "children": [
                {"id": 2, "text": "Seat Surface", "name": "seat_surface", "objs": ["new-0"]}]},
            {"id": 3, "text": "Chair Back", "name": "chair_back", "objs": ["new-1", "original-2"]},
            {"id": 4, "text": "Chair Base", "name": "chair_base", "children": [
                {"id": 5, "text": "Leg", "name": "leg", "objs": ["new-3"]},
                {"id": 6, "text": "Leg", "name": "leg", "objs": ["new-4"]}]}]}]"#;
        std::fs::write(dir.join(RESULT_FILE), tree).unwrap();
        if with_meta {
            std::fs::write(dir.join(META_FILE), r#"{"model_cat": "Chair", "anno_id": "42"}"#).unwrap();
        }
    }

    #[test]
    fn imports_annotation_folders_with_split_lists() {
        let tmp = tempfile::tempdir().unwrap();
        let data = tmp.path().join("data");
        write_chair(&data.join("42"), true);
        write_chair(&data.join("43"), false);
        std::fs::create_dir_all(data.join("44")).unwrap();
        std::fs::write(
            data.join("44").join(RESULT_FILE),
            r#"[{"name": "chair", "children": [{"name": "x"}]}]"#,
        )
        .unwrap();
        let splits = data.join("stats/train_val_test_split");
        std::fs::create_dir_all(&splits).unwrap();
        std::fs::write(
            splits.join("Chair.train.json"),
            r#"[{"anno_id": "42", "model_id": "a"}]"#,
        )
        .unwrap();
        std::fs::write(
            splits.join("Chair.test.json"),
            r#"[{"anno_id": "43", "model_id": "b"}]"#,
        )
        .unwrap();
        let out = tmp.path().join("ds");
        let r = import(&data, &out, &ImportOptions::default()).unwrap();
        let idx = DatasetIndex::load(&out).unwrap();
        assert_eq!(idx, r.index);
        assert_eq!(idx.shapes.len(), 2);
        assert_eq!(idx.skipped.len(), 1);
        assert!(
            idx.skipped[0].reason.contains("objs"),
            "{}",
            idx.skipped[0].reason
        );
        assert_eq!(idx.shapes[0].split, Split::Train);
        assert_eq!(idx.shapes[1].split, Split::Test);
        let shapes = idx.load_shapes(&out, None).unwrap();
        for s in &shapes {
            // Category from meta.json (42) or the root name (43), lower case either way.
            assert_eq!(s.category.as_deref(), Some("chair"));
            let labels: Vec<_> = s.parts.iter().map(|p| p.label.as_deref().unwrap()).collect();
            assert_eq!(labels, ["seat_surface", "chair_back", "leg", "leg"]);
            // The back's two pieces are one part: 1.0 x 1.0 x 0.1 around y = 0.75.
            let back = &s.parts[1].obb;
            assert!(
                (back.center - Vec3::new(0.0, 0.75, -0.45)).norm() < 1e-9,
                "{back:?}"
            );
            let mut l: Vec<f64> = back.lengths.iter().copied().collect();
            l.sort_by(f64::total_cmp);
            assert!((l[0] - 0.1).abs() < 1e-9 && (l[1] - 1.0).abs() < 1e-9 && (l[2] - 1.0).abs() < 1e-9);
            // Part meshes were written; the back's holds both pieces' 16 vertices.
            let mesh = out.join("shapes").join(s.parts[1].mesh.as_ref().unwrap());
            let groups = read_obj(&mesh).unwrap();
            assert_eq!(groups.iter().map(|g| g.mesh.positions.len()).sum::<usize>(), 16);
            // The builder pairs the mirrored legs.
            let h = s.hierarchy.as_ref().unwrap();
            assert_eq!(h.type_counts().2, 1);
        }
        // Restricting to another category keeps nothing.
        let opts = ImportOptions {
            category: Some("table".into()),
            overwrite: true,
            ..Default::default()
        };
        assert!(import(&data, &out, &opts).is_err());
    }

    #[test]
    fn explicit_split_folder_and_bad_piece_names() {
        let tmp = tempfile::tempdir().unwrap();
        let data = tmp.path().join("data");
        write_chair(&data.join("7"), true);
        let splits = tmp.path().join("splits");
        std::fs::create_dir_all(&splits).unwrap();
        std::fs::write(splits.join("Chair.val.json"), r#"[{"anno_id": 7}]"#).unwrap();
        let r = import_with_splits(
            &data,
            &tmp.path().join("ds"),
            &ImportOptions::default(),
            Some(&splits),
        )
        .unwrap();
        assert_eq!(r.index.shapes[0].split, Split::Test);
        let e = parse_result(
            r#"[{"name": "a", "objs": ["../../etc/passwd"]}]"#,
            Path::new("r.json"),
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("r.json") && e.contains("root.objs"), "{e}");
        let (root, leaves) =
            parse_result(r#"{"name": "lamp", "objs": ["new-1"]}"#, Path::new("r.json")).unwrap();
        assert_eq!((root.as_str(), leaves.len()), ("lamp", 1));
    }
}
