//! The versioned JSON shape format (see `docs/format.md`).

use crate::error::{read_text, write_file, Error, Result};
use crate::structure::Shape;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Value of the `format` field of every shape file.
pub const FORMAT_NAME: &str = "scores-shape";
/// The version this build writes and reads.
pub const FORMAT_VERSION: u32 = 1;

#[derive(Serialize)]
struct ShapeFileOut<'a> {
    format: &'static str,
    version: u32,
    #[serde(flatten)]
    shape: &'a Shape,
}

#[derive(Deserialize)]
struct Header {
    format: Option<String>,
    version: Option<u32>,
}

/// Serialises a shape to the JSON text of a shape file.
pub fn shape_to_string(shape: &Shape) -> String {
    serde_json::to_string_pretty(&ShapeFileOut {
        format: FORMAT_NAME,
        version: FORMAT_VERSION,
        shape,
    })
    .expect("shapes always serialise")
}

/// Parses shape-file text; `path` names the source in errors. The shape is validated.
pub fn shape_from_str(text: &str, path: &Path) -> Result<Shape> {
    let value: serde_json::Value = serde_json::from_str(text).map_err(|e| {
        Error::parse(
            path,
            format!("line {} column {}", e.line(), e.column()),
            e.to_string(),
        )
    })?;
    let header: Header =
        serde_json::from_value(value.clone()).map_err(|e| Error::parse(path, "header", e.to_string()))?;
    match header.format.as_deref() {
        Some(FORMAT_NAME) => {}
        Some(other) => {
            return Err(Error::parse(
                path,
                "format",
                format!("is {other:?}, expected {FORMAT_NAME:?}"),
            ))
        }
        None => {
            return Err(Error::parse(
                path,
                "format",
                "missing field (not a scores shape file?)",
            ))
        }
    }
    match header.version {
        Some(FORMAT_VERSION) => {}
        Some(v) => {
            return Err(Error::parse(
                path,
                "version",
                format!("version {v} is not supported (this build reads version {FORMAT_VERSION})"),
            ))
        }
        None => return Err(Error::parse(path, "version", "missing field")),
    }
    let mut obj = value;
    if let Some(map) = obj.as_object_mut() {
        map.remove("format");
        map.remove("version");
    }
    let shape: Shape = serde_path_to_error::deserialize(obj).map_err(|e| {
        let place = e.path().to_string();
        Error::parse(
            path,
            if place == "." { "shape".to_string() } else { place },
            e.into_inner().to_string(),
        )
    })?;
    shape.validate().map_err(|e| e.in_file(path))?;
    Ok(shape)
}

/// Reads and validates a shape file.
pub fn load_shape(path: impl AsRef<Path>) -> Result<Shape> {
    let path = path.as_ref();
    crate::io::staged::check_not_staging(path)?;
    shape_from_str(&read_text(path)?, path)
}

/// Writes a shape file (validating first, so no invalid file is ever written).
pub fn save_shape(shape: &Shape, path: impl AsRef<Path>) -> Result<()> {
    let path = path.as_ref();
    shape.validate().map_err(|e| e.in_file(path))?;
    write_file(path, shape_to_string(shape).as_bytes())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geom::{Obb, Symmetry, Vec3};
    use crate::structure::{Hierarchy, Node, Part, Provenance};

    fn sample() -> Shape {
        let leg = Obb::from_frame(
            Vec3::new(0.1234567890123, -0.3, 1.0 / 3.0),
            Vec3::new(0.05, 0.4, 0.05),
            Vec3::new(0.6, 0.8, 0.0),
            Vec3::new(-0.8, 0.6, 0.0),
        );
        let seat = Obb::axis_aligned(Vec3::zeros(), Vec3::new(1.0, 0.1, 1.0));
        let mut parts = vec![Part::from_obb(leg), Part::from_obb(seat)];
        parts[0].label = Some("leg".into());
        parts[1].provenance = Some(Provenance {
            shape: "chair-7".into(),
            part: 3,
        });
        parts[1].mesh = Some("meshes/1.obj".into());
        let h = Hierarchy {
            root: 3,
            nodes: vec![
                Node::Leaf { part: 0 },
                Node::Sym {
                    child: 0,
                    symmetry: Symmetry::Rotate {
                        axis: Vec3::y(),
                        point: Vec3::new(0.0, 0.0, 0.1),
                        count: 4,
                    },
                    copies: vec![],
                },
                Node::Leaf { part: 1 },
                Node::Adj { left: 1, right: 2 },
            ],
        };
        let mut s = Shape::new("demo", parts, Some(h));
        s.category = Some("chair".into());
        s
    }

    #[test]
    fn round_trip_is_exact() {
        let s = sample();
        let text = shape_to_string(&s);
        let back = shape_from_str(&text, Path::new("x.json")).unwrap();
        assert_eq!(back, s);
        assert_eq!(shape_to_string(&back), text);
    }

    #[test]
    fn nested_copies_round_trip_exactly() {
        use crate::structure::builder::{build_hierarchy, BuildOptions};
        use crate::structure::synthetic::chair;
        // Builder output on a turned, moved chair: nested groups with explicit copies and
        // symmetry parameters that are not round numbers.
        let turn = nalgebra::Rotation3::from_euler_angles(0.3, -1.1, 0.7);
        let boxes: Vec<Obb> = chair(true)
            .boxes
            .iter()
            .map(|b| b.rotated_about(&turn, &Vec3::new(0.1, 1.0 / 3.0, -0.2)))
            .collect();
        let h = build_hierarchy(&boxes, &BuildOptions::default());
        let nested = h.nodes.iter().any(|n| match n {
            Node::Sym { child, copies, .. } => {
                !copies.is_empty() && matches!(h.nodes[*child], Node::Sym { .. })
            }
            _ => false,
        });
        assert!(nested, "{h:?}");
        let s = Shape::new("nested", boxes.into_iter().map(Part::from_obb).collect(), Some(h));
        s.validate().unwrap();
        let text = shape_to_string(&s);
        let back = shape_from_str(&text, Path::new("n.json")).unwrap();
        assert_eq!(back, s);
        assert_eq!(shape_to_string(&back), text);
        // A copy count that does not fit the generator is refused with the node named.
        let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
        let nodes = v["hierarchy"]["nodes"].as_array_mut().unwrap();
        let outer = nodes
            .iter_mut()
            .find(|n| n["copies"].as_array().is_some_and(|c| c.len() == 2))
            .unwrap();
        outer["copies"].as_array_mut().unwrap().pop();
        let e = err(&v.to_string());
        assert!(
            e.contains("hierarchy node") && e.contains("expected (instances - 1)"),
            "{e}"
        );
    }

    proptest::proptest! {
        /// Any finite coordinates read back bit for bit (serde_json needs its
        /// `float_roundtrip` feature for this; the default parser can be off by one ulp).
        #[test]
        fn coordinates_round_trip_bit_for_bit(x in -1e3f64..1e3, y in -1e-300f64..1e-300, z in -1e6f64..1e6) {
            let mut s = sample();
            s.parts[0].obb.center = Vec3::new(x, y, z);
            let back = shape_from_str(&shape_to_string(&s), Path::new("p.json")).unwrap();
            proptest::prop_assert_eq!(back.parts[0].obb.center, s.parts[0].obb.center);
        }
    }

    fn err(text: &str) -> String {
        shape_from_str(text, Path::new("bad.json"))
            .unwrap_err()
            .to_string()
    }

    #[test]
    fn bad_files_name_the_problem() {
        let good = shape_to_string(&sample());
        assert!(err(&good[..good.len() / 2]).starts_with("bad.json: line"));
        assert!(err(&good.replace("scores-shape", "other")).contains("expected \"scores-shape\""));
        assert!(err(&good.replace("\"version\": 1", "\"version\": 7")).contains("version 7 is not supported"));
        let v: serde_json::Value = serde_json::from_str(&good).unwrap();
        let mut no_parts = v.clone();
        no_parts.as_object_mut().unwrap().remove("parts");
        assert!(err(&no_parts.to_string()).contains("missing field `parts`"));
        let mut nan = v.clone();
        nan["parts"][1]["obb"]["lengths"][0] = serde_json::json!(0.0);
        let e = err(&nan.to_string());
        assert!(e.contains("parts[1].obb") && e.contains("degenerate"), "{e}");
        let mut skew = v.clone();
        skew["parts"][0]["obb"]["axis2"] = serde_json::json!([0.6, 0.8, 0.0]);
        assert!(err(&skew.to_string()).contains("not orthogonal"));
        let mut uncovered = v.clone();
        uncovered["hierarchy"]["nodes"][2]["part"] = serde_json::json!(0);
        let e = err(&uncovered.to_string());
        assert!(
            e.starts_with("bad.json: hierarchy node") && e.contains("already covered"),
            "{e}"
        );
        let mut bad_index = v.clone();
        bad_index["hierarchy"]["root"] = serde_json::json!(17);
        assert!(err(&bad_index.to_string()).contains("root 17"));
        let mut unknown = v;
        unknown["parts"][0]["colour"] = serde_json::json!("red");
        assert!(err(&unknown.to_string()).contains("unknown field `colour`"));
    }
}
