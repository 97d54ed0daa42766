//! OFF mesh reader (the Princeton Segmentation Benchmark's mesh format).
//!
//! Accepted: a header keyword (`OFF`, or the `C`/`N`/`ST` variants whose extra per-vertex
//! values are ignored), the counts `vertices faces [edges]` (on the header line or the next),
//! one vertex per line (`x y z`, extra values such as colours ignored), one face per line
//! (`n i1 .. in`, extra values such as colours ignored). `#` starts a comment; blank lines are
//! skipped. Polygons are fan-triangulated; [`OffMesh::triangle_face`] maps triangles back to
//! file faces, which is what `.seg` files count. Anything else is an error naming the line.

use crate::error::{read_text, Error, Result};
use crate::geom::{Mesh, Vec3};
use std::path::Path;

/// A mesh read from an OFF file.
#[derive(Debug, Clone, PartialEq)]
pub struct OffMesh {
    /// The vertices and triangles, polygons fan-triangulated.
    pub mesh: Mesh,
    /// Number of faces (polygons) in the file.
    pub faces: usize,
    /// For each triangle of `mesh`, the index of the file face it came from.
    pub triangle_face: Vec<u32>,
}

/// Reads an OFF file.
pub fn read_off(path: impl AsRef<Path>) -> Result<OffMesh> {
    let path = path.as_ref();
    parse_off(&read_text(path)?, path)
}

/// Header keywords accepted; their prefixes only add per-vertex values, which are ignored.
const HEADERS: [&str; 8] = [
    "OFF", "COFF", "NOFF", "CNOFF", "STOFF", "STCOFF", "STNOFF", "STCNOFF",
];

/// Parses OFF text; `path` names the source in errors.
pub fn parse_off(text: &str, path: &Path) -> Result<OffMesh> {
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    let err = |line: usize, msg: String| Error::parse(path, format!("line {line}"), msg);
    let mut lines = text
        .lines()
        .enumerate()
        .map(|(i, l)| (i + 1, l.split('#').next().unwrap_or("").trim()))
        .filter(|(_, l)| !l.is_empty());
    let last_line = text.lines().count().max(1);
    let eof = |what: String| Error::parse(path, format!("end of file (line {last_line})"), what);

    let (hline, header) = lines
        .next()
        .ok_or_else(|| eof("empty file: expected the OFF header".into()))?;
    let mut tokens = header.split_ascii_whitespace();
    let keyword = tokens.next().unwrap_or("");
    if !HEADERS.contains(&keyword) {
        let hint = if keyword.ends_with("OFF") {
            " (only 3D OFF and its C/N/ST variants are supported)"
        } else {
            ""
        };
        return Err(err(
            hline,
            format!("expected the OFF header, found {:?}{hint}", clip(keyword)),
        ));
    }
    let rest: Vec<&str> = tokens.collect();
    let (cline, counts) = if rest.is_empty() {
        let (l, c) = lines
            .next()
            .ok_or_else(|| eof("file ends before the vertex and face counts".into()))?;
        (l, c.split_ascii_whitespace().collect::<Vec<_>>())
    } else {
        (hline, rest)
    };
    if !(2..=3).contains(&counts.len()) {
        return Err(err(
            cline,
            format!(
                "expected the counts 'vertices faces edges', found {:?}",
                clip(&counts.join(" "))
            ),
        ));
    }
    let count = |i: usize, what: &str| -> Result<usize> {
        counts[i].parse::<usize>().map_err(|_| {
            err(
                cline,
                format!("{what} count {:?} is not a non-negative integer", clip(counts[i])),
            )
        })
    };
    let nv = count(0, "vertex")?;
    let nf = count(1, "face")?;
    if counts.len() == 3 {
        count(2, "edge")?;
    }
    if nv > u32::MAX as usize {
        return Err(err(
            cline,
            format!("{nv} vertices are more than this reader supports"),
        ));
    }
    // Counts come from the file: never reserve more than the text could hold.
    let cap = text.len() / 4;
    let mut positions = Vec::with_capacity(nv.min(cap));
    for i in 0..nv {
        let (line, l) = lines.next().ok_or_else(|| {
            eof(format!(
                "file ends after {i} of {nv} vertices (truncated, or the header counts are wrong)"
            ))
        })?;
        let mut xyz = [0.0; 3];
        let mut t = l.split_ascii_whitespace();
        for (k, slot) in xyz.iter_mut().enumerate() {
            let tok = t
                .next()
                .ok_or_else(|| err(line, format!("vertex {i} has {k} coordinates, expected 3")))?;
            let v: f64 = tok.parse().map_err(|_| {
                err(
                    line,
                    format!("vertex {i}: coordinate {:?} is not a number", clip(tok)),
                )
            })?;
            if !v.is_finite() {
                return Err(err(
                    line,
                    format!("vertex {i}: coordinate {tok} is NaN or infinite"),
                ));
            }
            *slot = v;
        }
        positions.push(Vec3::from(xyz));
    }
    let mut triangles = Vec::with_capacity(nf.min(cap));
    let mut triangle_face = Vec::with_capacity(nf.min(cap));
    let mut corners: Vec<u32> = Vec::new();
    for f in 0..nf {
        let (line, l) = lines.next().ok_or_else(|| {
            eof(format!(
                "file ends after {f} of {nf} faces (truncated, or the header counts are wrong)"
            ))
        })?;
        let mut t = l.split_ascii_whitespace();
        let first = t.next().unwrap_or("");
        let n: usize = first.parse().map_err(|_| {
            err(
                line,
                format!(
                    "face {f}: vertex count {:?} is not a non-negative integer",
                    clip(first)
                ),
            )
        })?;
        if n < 3 {
            return Err(err(
                line,
                format!("face {f} has {n} vertices; a face needs at least 3"),
            ));
        }
        corners.clear();
        for k in 0..n {
            let tok = t
                .next()
                .ok_or_else(|| err(line, format!("face {f} says {n} vertices but lists {k}")))?;
            let v: usize = tok.parse().map_err(|_| {
                err(
                    line,
                    format!(
                        "face {f}: vertex index {:?} is not a non-negative integer",
                        clip(tok)
                    ),
                )
            })?;
            if v >= nv {
                return Err(err(
                    line,
                    format!("face {f}: vertex index {v} out of range (the file has {nv} vertices)"),
                ));
            }
            corners.push(v as u32);
        }
        // Values after the indices (face colours) are ignored.
        for k in 1..n - 1 {
            triangles.push([corners[0], corners[k], corners[k + 1]]);
            triangle_face.push(f as u32);
        }
    }
    if let Some((line, l)) = lines.next() {
        return Err(err(
            line,
            format!(
                "unexpected {:?} after the {nv} vertices and {nf} faces the header announces",
                clip(l)
            ),
        ));
    }
    Ok(OffMesh {
        mesh: Mesh { positions, triangles },
        faces: nf,
        triangle_face,
    })
}

/// A token or line shortened for an error message.
pub(crate) fn clip(s: &str) -> String {
    const MAX: usize = 40;
    if s.chars().count() <= MAX {
        s.to_string()
    } else {
        format!("{}...", s.chars().take(MAX).collect::<String>())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    const CUBE_QUADS: &str = "OFF\n# a unit square pyramid\n5 2 0\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n\n0.5 0.5 1 # apex\n4 0 1 2 3\n3 0 1 4 255 0 0\n";

    fn parse(s: &str) -> Result<OffMesh> {
        parse_off(s, Path::new("m.off"))
    }

    #[test]
    fn reads_polygons_comments_and_colours() {
        let m = parse(CUBE_QUADS).unwrap();
        assert_eq!(m.faces, 2);
        assert_eq!(m.mesh.positions.len(), 5);
        assert_eq!(m.mesh.positions[4], Vec3::new(0.5, 0.5, 1.0));
        assert_eq!(m.mesh.triangles, vec![[0, 1, 2], [0, 2, 3], [0, 1, 4]]);
        assert_eq!(m.triangle_face, vec![0, 0, 1]);
        // Counts on the header line, COFF vertex colours.
        let m = parse("COFF 3 1 0\n0 0 0 1 1 1 1\n1 0 0 1 1 1 1\n0 1 0 1 1 1 1\n3 2 1 0").unwrap();
        assert_eq!(m.mesh.triangles, vec![[2, 1, 0]]);
        assert!(m.mesh.validate().is_ok());
    }

    fn err_of(s: &str) -> String {
        parse(s).unwrap_err().to_string()
    }

    #[test]
    fn errors_name_the_line_and_problem() {
        let e = err_of("PLY\n");
        assert!(e.contains("m.off: line 1") && e.contains("OFF header"), "{e}");
        assert!(err_of("4OFF\n").contains("only 3D"));
        let e = err_of("OFF\n3 1\n0 0 0\n1 0 0\n");
        assert!(e.contains("end of file") && e.contains("2 of 3 vertices"), "{e}");
        let e = err_of("OFF\n3 1 0\n0 0 0\n1 x 0\n0 1 0\n3 0 1 2\n");
        assert!(e.contains("line 4") && e.contains("\"x\" is not a number"), "{e}");
        let e = err_of("OFF\n3 1 0\n0 0 0\n1 nan 0\n0 1 0\n3 0 1 2\n");
        assert!(e.contains("line 4") && e.contains("NaN"), "{e}");
        let e = err_of("OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 3\n");
        assert!(e.contains("line 6") && e.contains("index 3 out of range"), "{e}");
        let e = err_of("OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n4 0 1 2\n");
        assert!(e.contains("says 4 vertices but lists 3"), "{e}");
        let e = err_of("OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n2 0 1\n");
        assert!(e.contains("at least 3"), "{e}");
        let e = err_of("OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n3 0 1 2\n");
        assert!(
            e.contains("line 7") && e.contains("after the 3 vertices and 1 faces"),
            "{e}"
        );
        let e = err_of("OFF\n3 -1 0\n");
        assert!(e.contains("line 2") && e.contains("face count"), "{e}");
        let e = err_of("OFF\n3\n");
        assert!(e.contains("counts"), "{e}");
        let e = err_of("OFF\n0 0 0\n1 2\n");
        assert!(e.contains("line 3") && e.contains("unexpected"), "{e}");
        assert!(err_of("").contains("empty file"));
        // Huge counts do not allocate, they just run out of file.
        assert!(err_of("OFF\n4000000000 1 0\n0 0 0\n").contains("1 of 4000000000"));
        assert!(err_of("OFF\n99999999999 1 0\n0 0 0\n").contains("more than this reader supports"));
    }

    #[test]
    fn reads_a_real_psb_mesh() {
        let Some(path) = crate::shared_data_for_test("psb/off/101.off") else {
            return;
        };
        let m = read_off(&path).unwrap();
        assert_eq!((m.mesh.positions.len(), m.faces), (8499, 16998));
        assert_eq!(m.mesh.triangles.len(), 16998);
        assert_eq!(m.mesh.positions[0], Vec3::new(0.25249, 0.800481, 0.386195));
        assert_eq!(m.mesh.triangles[16997], [1232, 949, 1234]);
    }

    proptest! {
        #[test]
        fn truncations_and_flips_never_panic(cut in 0usize..200, pos in 0usize..200, byte in any::<u8>()) {
            let text = CUBE_QUADS.as_bytes();
            let cut = cut.min(text.len());
            let truncated = String::from_utf8_lossy(&text[..cut]).into_owned();
            let r = parse(&truncated);
            // Cutting anywhere before the last face's first index loses data: an error.
            if cut < CUBE_QUADS.find("3 0 1 4").unwrap() + 7 {
                prop_assert!(r.is_err());
            }
            let mut flipped = text.to_vec();
            let pos = pos % flipped.len();
            flipped[pos] = byte;
            if let Ok(m) = parse(&String::from_utf8_lossy(&flipped)) {
                prop_assert!(m.mesh.validate().is_ok());
                prop_assert_eq!(m.triangle_face.len(), m.mesh.triangles.len());
            }
        }

        #[test]
        fn random_text_never_panics(s in "(OFF\n)?[0-9 .e+\\-#\nNaf]{0,120}") {
            if let Ok(m) = parse(&s) {
                prop_assert!(m.mesh.validate().is_ok());
            }
        }
    }
}
