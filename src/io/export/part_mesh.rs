//! Reading a part's mesh file.
//!
//! A minimal OBJ reader (`v` and `f` lines; everything else is skipped) so that rendering and
//! export work before the full OBJ importer (`io::obj`) lands; it is meant to be replaced by that
//! reader behind the same function.

use crate::error::{read_text, Error, Result};
use crate::geom::{Mesh, Vec3};
use std::path::Path;

/// Reads a part mesh (OBJ). Polygons are fan-triangulated; negative (relative) indices and
/// `v/vt/vn` references are accepted. Errors name the file and line.
pub fn load_part_mesh(path: &Path) -> Result<Mesh> {
    let text = read_text(path)?;
    parse_obj(&text, path)
}

/// Parses OBJ text; `path` names the source in errors.
pub fn parse_obj(text: &str, path: &Path) -> Result<Mesh> {
    let mut positions: Vec<Vec3> = Vec::new();
    let mut triangles: Vec<[u32; 3]> = Vec::new();
    for (n, line) in text.lines().enumerate() {
        let place = || format!("line {}", n + 1);
        let line = line.split('#').next().unwrap_or("");
        let mut words = line.split_whitespace();
        match words.next() {
            Some("v") => {
                let mut c = [0.0; 3];
                for (k, slot) in c.iter_mut().enumerate() {
                    let w = words.next().ok_or_else(|| {
                        Error::parse(path, place(), format!("vertex has {k} coordinates, needs 3"))
                    })?;
                    *slot =
                        w.parse::<f64>().ok().filter(|x| x.is_finite()).ok_or_else(|| {
                            Error::parse(path, place(), format!("bad vertex coordinate {w:?}"))
                        })?;
                }
                if positions.len() >= u32::MAX as usize {
                    return Err(Error::parse(path, place(), "too many vertices"));
                }
                positions.push(Vec3::from(c));
            }
            Some("f") => {
                let mut face: Vec<u32> = Vec::new();
                for w in words {
                    let first = w.split('/').next().unwrap_or("");
                    let i: i64 = first
                        .parse()
                        .map_err(|_| Error::parse(path, place(), format!("bad vertex reference {w:?}")))?;
                    let count = positions.len() as i64;
                    let idx = if i > 0 { i - 1 } else { count + i };
                    if i == 0 || idx < 0 || idx >= count {
                        return Err(Error::parse(
                            path,
                            place(),
                            format!("vertex index {i} out of range ({count} vertices so far)"),
                        ));
                    }
                    face.push(idx as u32);
                }
                if face.len() < 3 {
                    return Err(Error::parse(
                        path,
                        place(),
                        format!("face has {} vertices, needs at least 3", face.len()),
                    ));
                }
                for k in 1..face.len() - 1 {
                    triangles.push([face[0], face[k], face[k + 1]]);
                }
            }
            _ => {}
        }
    }
    if triangles.is_empty() {
        return Err(Error::parse(path, "end of file", "mesh has no faces"));
    }
    Ok(Mesh { positions, triangles })
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    const QUAD: &str = "# a quad\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvn 0 0 1\nf 1//1 2//1 3//1 -1//1\n";

    #[test]
    fn reads_polygons_and_relative_indices() {
        let m = parse_obj(QUAD, Path::new("q.obj")).unwrap();
        assert_eq!(m.positions.len(), 4);
        assert_eq!(m.triangles, vec![[0, 1, 2], [0, 2, 3]]);
        assert!((m.area() - 1.0).abs() < 1e-12);
    }

    #[test]
    fn errors_name_file_and_line() {
        let p = Path::new("bad.obj");
        let cases = [
            ("v 0 0\nf 1 1 1\n", "line 1"),
            ("v 0 0 nan\n", "line 1"),
            ("v 0 0 0\nf 1 2 3\n", "line 2: vertex index 2 out of range"),
            ("v 0 0 0\nf 1 1\n", "needs at least 3"),
            ("v 0 0 0\nf 0 1 1\n", "vertex index 0"),
            ("v 0 0 0\n", "no faces"),
        ];
        for (text, want) in cases {
            let e = parse_obj(text, p).unwrap_err().to_string();
            assert!(e.contains("bad.obj") && e.contains(want), "{text:?}: {e}");
        }
    }

    proptest! {
        #[test]
        fn damaged_files_never_panic(cut in 0usize..QUAD.len(), pos in 0usize..QUAD.len(), byte in any::<u8>()) {
            let mut bytes = QUAD.as_bytes()[..cut].to_vec();
            if pos < bytes.len() {
                bytes[pos] = byte;
            }
            let text = String::from_utf8_lossy(&bytes);
            if let Ok(m) = parse_obj(&text, Path::new("x.obj")) {
                prop_assert!(m.validate().is_ok());
            }
        }
    }
}
