//! `.seg` segmentation reader (Princeton Segmentation Benchmark): one line per mesh face, holding
//! the face's segment id (a non-negative integer). Trailing blank lines are allowed; any other
//! line that is not exactly one integer is an error, and so is a line count that differs from
//! the mesh's face count.

use super::off::clip;
use crate::error::{read_text, Error, Result};
use std::path::Path;

/// Reads a `.seg` file for a mesh with `faces` faces: the segment id of every face.
pub fn read_seg(path: impl AsRef<Path>, faces: usize) -> Result<Vec<u32>> {
    let path = path.as_ref();
    parse_seg(&read_text(path)?, path, faces)
}

/// Parses `.seg` text; `path` names the source in errors.
pub fn parse_seg(text: &str, path: &Path, faces: usize) -> Result<Vec<u32>> {
    let body = text.trim_end();
    let mut ids = Vec::with_capacity(faces.min(text.len() / 2 + 1));
    if !body.is_empty() {
        for (i, line) in body.lines().enumerate() {
            let l = line.trim();
            let place = || format!("line {}", i + 1);
            if l.is_empty() {
                return Err(Error::parse(
                    path,
                    place(),
                    "blank line where a segment id was expected",
                ));
            }
            let id: u32 = l.parse().map_err(|_| {
                Error::parse(
                    path,
                    place(),
                    format!("{:?} is not a segment id (a non-negative integer)", clip(l)),
                )
            })?;
            ids.push(id);
        }
    }
    if ids.len() != faces {
        let place = if ids.len() > faces {
            format!("line {}", faces + 1)
        } else {
            "end of file".to_string()
        };
        return Err(Error::parse(
            path,
            place,
            format!(
                "the file has {} segment ids but the mesh has {faces} faces (one id per face is needed)",
                ids.len()
            ),
        ));
    }
    Ok(ids)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn parse(s: &str, n: usize) -> Result<Vec<u32>> {
        parse_seg(s, Path::new("m.seg"), n)
    }

    #[test]
    fn reads_ids_and_checks_the_count() {
        assert_eq!(parse("0\n3\n 2 \n\n", 3).unwrap(), vec![0, 3, 2]);
        assert_eq!(parse("", 0).unwrap(), Vec::<u32>::new());
        let e = parse("0\n1\n", 3).unwrap_err().to_string();
        assert!(
            e.contains("m.seg") && e.contains("2 segment ids") && e.contains("3 faces"),
            "{e}"
        );
        let e = parse("0\n1\n1\n1\n", 3).unwrap_err().to_string();
        assert!(e.contains("4 segment ids") && e.contains("3 faces"), "{e}");
    }

    #[test]
    fn rejects_bad_lines() {
        for (text, line) in [
            ("0\nx\n1\n", 2),
            ("0\n-1\n1\n", 2),
            ("0\n1 2\n1\n", 2),
            ("0\n\n1\n", 2),
            ("1.5\n", 1),
        ] {
            let e = parse(text, 3).unwrap_err().to_string();
            assert!(e.contains(&format!("m.seg: line {line}")), "{text:?}: {e}");
        }
    }

    #[test]
    fn reads_a_real_segmentation() {
        let Some(path) = crate::shared_data_for_test("psb/seg/101/101_0.seg") else {
            return;
        };
        let ids = read_seg(&path, 16998).unwrap();
        assert_eq!(ids.iter().filter(|&&s| s == 5).count(), 4499);
        assert_eq!(*ids.iter().max().unwrap(), 7);
        assert!(read_seg(&path, 16997).is_err());
    }

    proptest! {
        #[test]
        fn never_panics(s in "[0-9 \n\\-xa.]{0,60}", n in 0usize..20) {
            if let Ok(ids) = parse(&s, n) {
                prop_assert_eq!(ids.len(), n);
            }
        }
    }
}
