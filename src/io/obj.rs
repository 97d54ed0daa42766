//! Wavefront OBJ: a reader that splits a file into its groups/objects, a writer for one mesh
//! (part meshes are stored as OBJ files beside the shape JSON), and the importer of segmented
//! OBJ files where each group or object is one part.
//!
//! Hand-written rather than `tobj`, whose errors carry no line numbers. Reader rules:
//! `v x y z [w | r g b]`, `vt`, `vn` (counted, so `v/vt/vn` references can be checked),
//! `f` with `v`, `v/vt`, `v//vn`, `v/vt/vn` corners and 1-based or negative (relative)
//! indices, polygons fan-triangulated. `o NAME` starts an object, `g NAME` a group; a part is
//! named `object/group` (or whichever of the two is set, or `default`), and faces of a name that
//! appears again join its earlier faces. Known statements that carry no triangles (`s`, `usemtl`,
//! `mtllib`, `l`, `p`, curves...) are ignored; unknown ones are errors.

use super::dataset::{split_for, DatasetWriter, Split};
use super::off::clip;
use super::{ImportOptions, ImportReport};
use crate::error::{read_text, write_file, Error, Result};
use crate::geom::fit::fit_mesh;
use crate::geom::{Mesh, Vec3};
use crate::structure::builder::{build_hierarchy, BuildOptions};
use crate::structure::{Part, Provenance, Shape};
use rayon::prelude::*;
use std::collections::{HashMap, HashSet};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// One group (or object) of an OBJ file, with only the vertices its faces use.
#[derive(Debug, Clone, PartialEq)]
pub struct ObjGroup {
    /// `object/group`, whichever of the two is set, or `default` when neither is.
    pub name: String,
    /// The group's triangles (polygons fan-triangulated), renumbered over the vertices they use.
    pub mesh: Mesh,
}

/// Statements that carry no triangle geometry; skipped.
const IGNORED: [&str; 31] = [
    "vp",
    "l",
    "p",
    "s",
    "mg",
    "usemtl",
    "mtllib",
    "usemap",
    "maplib",
    "cstype",
    "deg",
    "bmat",
    "step",
    "curv",
    "curv2",
    "surf",
    "parm",
    "trim",
    "hole",
    "scrv",
    "sp",
    "end",
    "con",
    "bevel",
    "c_interp",
    "d_interp",
    "lod",
    "shadow_obj",
    "trace_obj",
    "ctech",
    "stech",
];

/// Reads an OBJ file into its groups, in order of first appearance; groups without faces are
/// left out.
pub fn read_obj(path: impl AsRef<Path>) -> Result<Vec<ObjGroup>> {
    let path = path.as_ref();
    parse_obj(&read_text(path)?, path)
}

/// Parses OBJ text; `path` names the source in errors.
pub fn parse_obj(text: &str, path: &Path) -> Result<Vec<ObjGroup>> {
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    let mut positions: Vec<Vec3> = Vec::new();
    let (mut n_vt, mut n_vn) = (0usize, 0usize);
    let mut groups: Vec<(String, Vec<[u32; 3]>)> = Vec::new();
    let mut by_name: HashMap<String, usize> = HashMap::new();
    let (mut object, mut group): (Option<String>, Option<String>) = (None, None);
    let mut current: Option<usize> = None;
    let mut corners: Vec<u32> = Vec::new();
    for (i, raw) in text.lines().enumerate() {
        let err = |msg: String| Error::parse(path, format!("line {}", i + 1), msg);
        let line = raw.split('#').next().unwrap_or("");
        let mut tokens = line.split_ascii_whitespace();
        let Some(keyword) = tokens.next() else {
            continue;
        };
        match keyword {
            "v" | "vt" | "vn" => {
                let mut vals = [0.0; 3];
                let mut n = 0;
                for tok in tokens {
                    let v: f64 = tok
                        .parse()
                        .map_err(|_| err(format!("{keyword}: {:?} is not a number", clip(tok))))?;
                    if !v.is_finite() {
                        return Err(err(format!("{keyword}: value {tok} is NaN or infinite")));
                    }
                    if n < 3 {
                        vals[n] = v;
                    }
                    n += 1;
                }
                let (lo, hi) = match keyword {
                    "v" => (3, 7),
                    "vt" => (1, 3),
                    _ => (3, 3),
                };
                if n < lo || n > hi {
                    return Err(err(format!(
                        "{keyword} has {n} values, expected {}",
                        if lo == hi {
                            lo.to_string()
                        } else {
                            format!("{lo} to {hi}")
                        }
                    )));
                }
                match keyword {
                    "v" => {
                        if positions.len() >= u32::MAX as usize {
                            return Err(err("too many vertices".into()));
                        }
                        positions.push(Vec3::from(vals));
                    }
                    "vt" => n_vt += 1,
                    _ => n_vn += 1,
                }
            }
            "f" | "fo" => {
                corners.clear();
                for tok in tokens {
                    if tok.split('/').count() > 3 {
                        return Err(err(format!(
                            "face corner {:?} has more than 3 '/' fields",
                            clip(tok)
                        )));
                    }
                    let mut fields = tok.split('/');
                    let v = fields.next().unwrap_or("");
                    corners.push(resolve(v, positions.len(), "vertex").map_err(&err)? as u32);
                    for (what, count) in [("texture coordinate", n_vt), ("normal", n_vn)] {
                        match fields.next() {
                            Some("") | None => {}
                            Some(f) => {
                                resolve(f, count, what).map_err(&err)?;
                            }
                        }
                    }
                }
                if corners.len() < 3 {
                    return Err(err(format!(
                        "face has {} vertices; a face needs at least 3",
                        corners.len()
                    )));
                }
                let g = match current {
                    Some(g) => g,
                    None => {
                        let name = match (&object, &group) {
                            (Some(o), Some(g)) => format!("{o}/{g}"),
                            (Some(n), None) | (None, Some(n)) => n.clone(),
                            (None, None) => "default".to_string(),
                        };
                        let next = groups.len();
                        let g = *by_name.entry(name.clone()).or_insert(next);
                        if g == next {
                            groups.push((name, Vec::new()));
                        }
                        current = Some(g);
                        g
                    }
                };
                let tris = &mut groups[g].1;
                for k in 1..corners.len() - 1 {
                    tris.push([corners[0], corners[k], corners[k + 1]]);
                }
            }
            "o" | "g" => {
                let name = tokens.collect::<Vec<_>>().join(" ");
                let name = (!name.is_empty()).then_some(name);
                if keyword == "o" {
                    object = name;
                    group = None;
                } else {
                    group = name;
                }
                current = None;
            }
            k if IGNORED.contains(&k) => {}
            k => return Err(err(format!("unknown statement {:?}", clip(k)))),
        }
    }
    Ok(groups
        .into_iter()
        .map(|(name, triangles)| ObjGroup {
            name,
            mesh: sub_mesh(&positions, &triangles),
        })
        .collect())
}

/// The mesh of some triangles over shared `positions`, keeping only the vertices they use
/// (renumbered in order of first use). Indices must be in range.
pub(crate) fn sub_mesh(positions: &[Vec3], triangles: &[[u32; 3]]) -> Mesh {
    let mut map: HashMap<u32, u32> = HashMap::with_capacity(triangles.len());
    let mut out = Vec::new();
    let triangles = triangles
        .iter()
        .map(|t| {
            t.map(|v| {
                *map.entry(v).or_insert_with(|| {
                    out.push(positions[v as usize]);
                    (out.len() - 1) as u32
                })
            })
        })
        .collect();
    Mesh {
        positions: out,
        triangles,
    }
}

/// A 0-based index from an OBJ reference (1-based, or negative: relative to the `count` items
/// defined so far).
fn resolve(tok: &str, count: usize, what: &str) -> std::result::Result<usize, String> {
    let k: i64 = tok
        .parse()
        .map_err(|_| format!("{what} index {:?} is not an integer", clip(tok)))?;
    let idx = match k {
        0 => return Err(format!("{what} index 0 is invalid (OBJ indices start at 1)")),
        k if k > 0 => (k - 1) as u64,
        k => {
            let back = k.unsigned_abs();
            if back > count as u64 {
                return Err(format!(
                    "{what} index {k} reaches before the first {what} ({count} defined so far)"
                ));
            }
            count as u64 - back
        }
    };
    if idx >= count as u64 {
        return Err(format!("{what} index {k} out of range ({count} defined so far)"));
    }
    Ok(idx as usize)
}

/// OBJ text of one mesh: `v` lines with shortest round-trip numbers, then `f` lines.
pub fn obj_string(mesh: &Mesh) -> String {
    let mut s = String::with_capacity(mesh.positions.len() * 30 + mesh.triangles.len() * 20);
    for p in &mesh.positions {
        let _ = writeln!(s, "v {} {} {}", p.x, p.y, p.z);
    }
    for t in &mesh.triangles {
        let _ = writeln!(s, "f {} {} {}", t[0] + 1, t[1] + 1, t[2] + 1);
    }
    s
}

/// Writes one mesh as an OBJ file (creating its folder).
pub fn write_obj(path: impl AsRef<Path>, mesh: &Mesh) -> Result<()> {
    write_file(path, obj_string(mesh).as_bytes())
}

/// A part's geometry before it becomes a [`Part`].
pub(crate) struct PartMesh {
    pub label: Option<String>,
    pub mesh: Mesh,
    pub provenance: Option<Provenance>,
}

/// A shape ready to be written: the shape and the OBJ text of each part mesh, by file name in
/// the shape's side folder.
pub(crate) struct PreparedShape {
    pub shape: Shape,
    pub meshes: Vec<(String, String)>,
}

/// Fits a tight box to each part mesh, builds the hierarchy, and names the mesh files
/// `<id>/part_K.obj` (relative to the shape file's folder).
pub(crate) fn prepare_shape(
    id: &str,
    category: Option<String>,
    parts: Vec<PartMesh>,
) -> Result<PreparedShape> {
    if parts.is_empty() {
        return Err(Error::invalid(format!("shape {id}"), "has no parts with faces"));
    }
    let mut out = Vec::with_capacity(parts.len());
    let mut meshes = Vec::with_capacity(parts.len());
    for (k, p) in parts.into_iter().enumerate() {
        let obb = fit_mesh(&p.mesh)
            .map_err(|e| Error::invalid(format!("shape {id} part {k}"), format!("cannot fit a box: {e}")))?;
        let file = format!("part_{k}.obj");
        out.push(Part {
            obb,
            label: p.label,
            mesh: Some(format!("{id}/{file}")),
            provenance: p.provenance,
        });
        meshes.push((file, obj_string(&p.mesh)));
    }
    let boxes: Vec<_> = out.iter().map(|p| p.obb).collect();
    let hierarchy = build_hierarchy(&boxes, &BuildOptions::default());
    let mut shape = Shape::new(id, out, Some(hierarchy));
    shape.category = category;
    shape.validate()?;
    Ok(PreparedShape { shape, meshes })
}

/// Writes a prepared shape's mesh files, then its shape file.
pub(crate) fn write_prepared(w: &mut DatasetWriter, p: &PreparedShape, split: Split) -> Result<()> {
    let dir = w.side_dir(&p.shape.id);
    for (file, text) in &p.meshes {
        write_file(dir.join(file), text.as_bytes())?;
    }
    w.add(&p.shape, split)
}

/// Imports segmented OBJ files (one group/object per part): `input` is one `.obj` file or a
/// folder of them (not recursive). One shape per file, id = file stem, category from
/// `opts.category`. Files that cannot be read are listed in `index.skipped`; the import fails
/// only when no file could be imported or the output cannot be written.
pub fn import(input: &Path, out: &Path, opts: &ImportOptions) -> Result<ImportReport> {
    let files = obj_files(input)?;
    let results: Vec<(PathBuf, Result<PreparedShape>)> = files
        .par_iter()
        .map(|f| (f.clone(), import_file(f, opts)))
        .collect();
    write_file_dataset(
        input,
        out,
        "obj",
        opts,
        results,
        Vec::new(),
        &|files, ok, skipped, parts| {
            format!("{files} OBJ files: {ok} shapes with {parts} parts imported, {skipped} skipped")
        },
    )
}

/// Writes shapes prepared one per file (by a mesh importer) as a dataset of `kind`: the split
/// by a hash of the id, a repeated id or an unreadable file skipped and listed. Fails only when
/// no file could be imported or the output cannot be written. `summary(files, imported,
/// skipped, parts)` is the first note; `notes` follow it.
pub(crate) fn write_file_dataset(
    input: &Path,
    out: &Path,
    kind: &str,
    opts: &ImportOptions,
    results: Vec<(PathBuf, Result<PreparedShape>)>,
    notes: Vec<String>,
    summary: &dyn Fn(usize, usize, usize, usize) -> String,
) -> Result<ImportReport> {
    let files = results.len();
    let mut ok = Vec::new();
    let mut skipped = Vec::new();
    let mut seen = HashSet::new();
    for (file, r) in results {
        let name = file.display().to_string();
        match r {
            Ok(p) if !seen.insert(p.shape.id.clone()) => skipped.push((
                name,
                format!("shape id {:?} is used by an earlier file", p.shape.id),
            )),
            Ok(p) => ok.push(p),
            Err(e) => skipped.push((name, e.to_string())),
        }
    }
    if ok.is_empty() {
        let why: Vec<String> = skipped.iter().take(3).map(|(_, r)| r.clone()).collect();
        return Err(Error::invalid(
            input.display().to_string(),
            format!("no shape could be imported: {}", why.join("; ")),
        ));
    }
    let rule = format!(
        "hash of the shape id (seed {}), test fraction {}",
        opts.seed, opts.test_fraction
    );
    let mut w = DatasetWriter::create(out, kind, &input.display().to_string(), &rule, opts.overwrite)?;
    let parts: usize = ok.iter().map(|p| p.shape.parts.len()).sum();
    for p in &ok {
        let split = split_for(p.shape.id.as_bytes(), opts.seed, opts.test_fraction);
        write_prepared(&mut w, p, split)?;
    }
    for (source, reason) in &skipped {
        w.skip(source.clone(), reason.clone());
    }
    let mut all_notes = vec![summary(files, ok.len(), skipped.len(), parts)];
    all_notes.extend(notes);
    all_notes.extend(skipped.iter().map(|(s, r)| format!("skipped {s}: {r}")));
    Ok(ImportReport {
        index: w.finish()?,
        notes: all_notes,
    })
}

/// The `.obj` files to import: the input itself, or the folder's `.obj` files sorted by name.
fn obj_files(input: &Path) -> Result<Vec<PathBuf>> {
    let meta = std::fs::metadata(input).map_err(|e| Error::io(input, e))?;
    if meta.is_file() {
        return Ok(vec![input.to_path_buf()]);
    }
    let mut files: Vec<PathBuf> = std::fs::read_dir(input)
        .map_err(|e| Error::io(input, e))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.is_file() && p.extension().is_some_and(|x| x.eq_ignore_ascii_case("obj")))
        .collect();
    files.sort();
    if files.is_empty() {
        return Err(Error::invalid(
            input.display().to_string(),
            "the folder holds no .obj files",
        ));
    }
    Ok(files)
}

fn import_file(file: &Path, opts: &ImportOptions) -> Result<PreparedShape> {
    let id = file
        .file_stem()
        .and_then(|s| s.to_str())
        .filter(|s| !s.is_empty())
        .ok_or_else(|| Error::invalid(file.display().to_string(), "file name is not valid UTF-8"))?;
    let id = crate::io::dataset::safe_id(id);
    let groups = read_obj(file)?;
    if groups.is_empty() {
        return Err(Error::invalid(
            file.display().to_string(),
            "the file has no faces",
        ));
    }
    let parts = groups
        .into_iter()
        .enumerate()
        .map(|(k, g)| PartMesh {
            label: Some(g.name),
            mesh: g.mesh,
            provenance: Some(Provenance {
                shape: id.clone(),
                part: k,
            }),
        })
        .collect();
    prepare_shape(&id, opts.category.clone(), parts).map_err(|e| e.in_file(file))
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    const TWO_PARTS: &str =
        "# two parts\nmtllib x.mtl\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvt 0 0\nvn 0 0 1\n\
g seat\nusemtl wood\ns 1\nf 1/1/1 2/1/1 3/1/1 4/1/1\nv 0 0 1\nv 1 0 1\nv 0 1 1\ng back\nf -3//1 -2//1 -1//1\n\
g seat\nf 1/1 3/1 4/1\n";

    fn parse(s: &str) -> Result<Vec<ObjGroup>> {
        parse_obj(s, Path::new("m.obj"))
    }

    #[test]
    fn reads_groups_corner_forms_and_negative_indices() {
        let g = parse(TWO_PARTS).unwrap();
        assert_eq!(g.len(), 2);
        assert_eq!(g[0].name, "seat");
        // Quad fan + the later triangle of the same group.
        assert_eq!(g[0].mesh.triangles, vec![[0, 1, 2], [0, 2, 3], [0, 2, 3]]);
        assert_eq!(g[0].mesh.positions.len(), 4);
        assert_eq!(g[1].name, "back");
        assert_eq!(g[1].mesh.triangles, vec![[0, 1, 2]]);
        assert_eq!(
            g[1].mesh.positions,
            vec![
                Vec3::new(0.0, 0.0, 1.0),
                Vec3::new(1.0, 0.0, 1.0),
                Vec3::new(0.0, 1.0, 1.0)
            ]
        );
        let g = parse("o a\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\ng x\nf 1 2 3\no b\nf 3 2 1\n").unwrap();
        let names: Vec<&str> = g.iter().map(|g| g.name.as_str()).collect();
        assert_eq!(names, ["a", "a/x", "b"]);
        let g = parse("v 0 0 0 1 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n").unwrap();
        assert_eq!(g[0].name, "default");
    }

    fn err_of(s: &str) -> String {
        parse(s).unwrap_err().to_string()
    }

    #[test]
    fn errors_name_the_line_and_problem() {
        let base = "v 0 0 0\nv 1 0 0\nv 0 1 0\n";
        for (body, want) in [
            ("f 1 2 4\n", "vertex index 4 out of range"),
            ("f 1 2 0\n", "index 0 is invalid"),
            ("f 1 2 -4\n", "reaches before the first vertex"),
            ("f 1/1 2 3\n", "texture coordinate index 1 out of range"),
            ("f 1//2 2 3\n", "normal index 2 out of range"),
            ("f 1/a 2 3\n", "\"a\" is not an integer"),
            ("f 1/1/1/1 2 3\n", "more than 3"),
            ("f 1 2\n", "at least 3"),
            ("v 1 2\n", "v has 2 values"),
            ("v 1 nan 2\n", "NaN"),
            ("v 1 x 2\n", "\"x\" is not a number"),
            ("vn 1 0\n", "vn has 2 values"),
            ("bogus 1\n", "unknown statement \"bogus\""),
        ] {
            let e = err_of(&format!("{base}{body}"));
            assert!(e.contains("m.obj: line 4") && e.contains(want), "{body:?}: {e}");
        }
    }

    #[test]
    fn writer_round_trips_exactly() {
        let mesh = Mesh::new(
            vec![
                Vec3::new(0.1, -2.5e-7, 1.0 / 3.0),
                Vec3::new(1e6, 0.0, -0.0),
                Vec3::new(std::f64::consts::PI, 2.0, 7.0),
            ],
            vec![[0, 1, 2], [2, 1, 0]],
        )
        .unwrap();
        let tmp = tempfile::tempdir().unwrap();
        let path = tmp.path().join("a/b.obj");
        write_obj(&path, &mesh).unwrap();
        let back = read_obj(&path).unwrap();
        assert_eq!(back.len(), 1);
        assert_eq!(back[0].mesh, mesh);
    }

    #[test]
    fn imports_a_folder_of_segmented_objs() {
        let tmp = tempfile::tempdir().unwrap();
        let src = tmp.path().join("src");
        std::fs::create_dir_all(&src).unwrap();
        // Two boxes stacked: a "seat" slab and a "back" slab, as separate objects.
        let slab = |lo: [f64; 3], hi: [f64; 3], base: usize| {
            let mut s = String::new();
            for i in 0..8 {
                let c = [0, 1, 2].map(|k| if i >> k & 1 == 1 { hi[k] } else { lo[k] });
                s += &format!("v {} {} {}\n", c[0], c[1], c[2]);
            }
            for f in [
                [0, 1, 3, 2],
                [4, 6, 7, 5],
                [0, 4, 5, 1],
                [2, 3, 7, 6],
                [0, 2, 6, 4],
                [1, 5, 7, 3],
            ] {
                s += &format!(
                    "f {} {} {} {}\n",
                    f[0] + base,
                    f[1] + base,
                    f[2] + base,
                    f[3] + base
                );
            }
            s
        };
        let chair = format!(
            "o seat\n{}o back\n{}",
            slab([0.0, 0.0, 0.0], [1.0, 0.1, 1.0], 1),
            slab([0.0, 0.1, 0.9], [1.0, 1.0, 1.0], 9)
        );
        std::fs::write(src.join("chair1.obj"), &chair).unwrap();
        std::fs::write(src.join("broken.obj"), "v 0 0 0\nf 1 2 3\n").unwrap();
        std::fs::write(src.join("notes.txt"), "not a mesh").unwrap();
        let out = tmp.path().join("ds");
        let opts = ImportOptions {
            category: Some("chair".into()),
            ..Default::default()
        };
        let report = import(&src, &out, &opts).unwrap();
        let idx = &report.index;
        assert_eq!(idx.shapes.len(), 1);
        assert_eq!(idx.skipped.len(), 1);
        assert!(idx.skipped[0].source.ends_with("broken.obj"));
        assert!(
            idx.skipped[0].reason.contains("line 2"),
            "{}",
            idx.skipped[0].reason
        );
        let shape = crate::io::load_shape(out.join(&idx.shapes[0].file)).unwrap();
        assert_eq!(shape.id, "chair1");
        assert_eq!(shape.category.as_deref(), Some("chair"));
        assert_eq!(shape.parts.len(), 2);
        let seat = &shape.parts[0];
        assert_eq!(seat.label.as_deref(), Some("seat"));
        assert_eq!(seat.mesh.as_deref(), Some("chair1/part_0.obj"));
        assert!((seat.obb.center - Vec3::new(0.5, 0.05, 0.5)).norm() < 1e-9);
        assert!((seat.obb.lengths - Vec3::new(1.0, 0.1, 1.0)).norm() < 1e-9);
        let back = &shape.parts[1];
        assert!(
            (back.obb.lengths - Vec3::new(1.0, 0.9, 0.1)).norm() < 1e-9,
            "{:?}",
            back.obb
        );
        // The part mesh file sits beside the shape file and reads back.
        let part = read_obj(out.join("shapes").join(seat.mesh.as_ref().unwrap())).unwrap();
        assert_eq!(part[0].mesh.triangles.len(), 12);
        shape.hierarchy.as_ref().unwrap().validate(2).unwrap();
        // A second import into the same folder refuses without overwrite.
        assert!(import(&src, &out, &opts).is_err());
        // Single-file input works too, and a folder of only broken files is an error.
        let single = import(&src.join("chair1.obj"), &tmp.path().join("one"), &opts).unwrap();
        assert_eq!(single.index.shapes.len(), 1);
        let e = import(&src.join("broken.obj"), &tmp.path().join("none"), &opts).unwrap_err();
        assert!(e.to_string().contains("no shape could be imported"), "{e}");
        assert!(!tmp.path().join("none").exists());
    }

    proptest! {
        #[test]
        fn truncations_and_flips_never_panic(cut in 0usize..400, pos in 0usize..400, byte in any::<u8>()) {
            let text = TWO_PARTS.as_bytes();
            let cut = cut.min(text.len());
            if let Ok(groups) = parse(&String::from_utf8_lossy(&text[..cut])) {
                for g in groups {
                    prop_assert!(g.mesh.validate().is_ok());
                }
            }
            let mut flipped = text.to_vec();
            let pos = pos % flipped.len();
            flipped[pos] = byte;
            if let Ok(groups) = parse(&String::from_utf8_lossy(&flipped)) {
                for g in groups {
                    prop_assert!(g.mesh.validate().is_ok());
                    prop_assert!(!g.mesh.triangles.is_empty());
                }
            }
        }

        #[test]
        fn random_text_never_panics(s in "([vfog] [0-9 /\\-]{0,12}\n){0,12}") {
            if let Ok(groups) = parse(&s) {
                for g in groups {
                    prop_assert!(g.mesh.validate().is_ok());
                }
            }
        }
    }
}
