//! Wavefront OBJ (+ MTL) writer: one `o`/`g` per part instance, one material per part.

use super::{color_of, instance_name, PlacedPart, Rgb};
use crate::structure::Shape;
use std::fmt::Write;

/// Name of part `p`'s material.
fn material(p: usize) -> String {
    format!("part{p}")
}

/// The OBJ text of placed parts. Coordinates are written as the shortest decimals that read
/// back to the same `f64`, so a round trip is exact. `mtl` names the material library to
/// reference, if any.
pub fn to_obj(shape: &Shape, parts: &[PlacedPart], mtl: Option<&str>) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "# scores export of shape {}", shape.id);
    let _ = writeln!(s, "# {} part instances", parts.len());
    if let Some(m) = mtl {
        let _ = writeln!(s, "mtllib {m}");
    }
    let mut base = 1usize;
    for p in parts {
        let name = instance_name(shape, &p.instance);
        let _ = writeln!(s, "o {name}\ng {name}");
        if mtl.is_some() {
            let _ = writeln!(s, "usemtl {}", material(p.instance.part));
        }
        for v in &p.mesh.positions {
            let _ = writeln!(s, "v {} {} {}", v.x, v.y, v.z);
        }
        for t in &p.mesh.triangles {
            let [a, b, c] = t.map(|i| i as usize + base);
            let _ = writeln!(s, "f {a} {b} {c}");
        }
        base += p.mesh.positions.len();
    }
    s
}

/// The MTL text with one diffuse material per part.
pub fn to_mtl(shape: &Shape, colors: &[Rgb]) -> String {
    let mut s = format!("# scores part colours of shape {}\n", shape.id);
    for p in 0..shape.parts.len() {
        let [r, g, b] = color_of(colors, p).map(|c| c as f64 / 255.0);
        let _ = writeln!(
            s,
            "newmtl {}\nKa 0 0 0\nKd {r:.4} {g:.4} {b:.4}\nKs 0 0 0\nd 1\nillum 1\n",
            material(p)
        );
    }
    s
}
