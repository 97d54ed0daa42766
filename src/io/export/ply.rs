//! Stanford PLY writer (binary little-endian or ASCII): float positions, per-vertex part colour,
//! triangle faces.

use super::{color_of, PlacedPart, Rgb};
use crate::error::{Error, Result};
use crate::structure::Shape;
use std::fmt::Write;

/// The PLY file of placed parts; every vertex carries its part's colour.
pub fn to_ply(shape: &Shape, parts: &[PlacedPart], colors: &[Rgb], ascii: bool) -> Result<Vec<u8>> {
    super::ensure_f32_range(shape, parts)?;
    let vertices: usize = parts.iter().map(|p| p.mesh.positions.len()).sum();
    let faces: usize = parts.iter().map(|p| p.mesh.triangles.len()).sum();
    if vertices > i32::MAX as usize {
        return Err(Error::invalid(
            format!("shape {}", shape.id),
            format!("{vertices} vertices are too many for a PLY file"),
        ));
    }
    let mut header = String::from("ply\n");
    header += if ascii {
        "format ascii 1.0\n"
    } else {
        "format binary_little_endian 1.0\n"
    };
    // Comments must stay on one line.
    let id: String = shape
        .id
        .chars()
        .map(|c| if c.is_control() { ' ' } else { c })
        .collect();
    let _ = writeln!(header, "comment scores export of shape {id}");
    let _ = writeln!(header, "element vertex {vertices}");
    header += "property float x\nproperty float y\nproperty float z\n";
    header += "property uchar red\nproperty uchar green\nproperty uchar blue\n";
    let _ = writeln!(header, "element face {faces}");
    header += "property list uchar int vertex_indices\nend_header\n";

    let mut out = header.into_bytes();
    if ascii {
        let mut body = String::new();
        for p in parts {
            let [r, g, b] = color_of(colors, p.instance.part);
            for v in &p.mesh.positions {
                let _ = writeln!(body, "{} {} {} {r} {g} {b}", v.x as f32, v.y as f32, v.z as f32);
            }
        }
        let mut base = 0usize;
        for p in parts {
            for t in &p.mesh.triangles {
                let [a, b, c] = t.map(|i| i as usize + base);
                let _ = writeln!(body, "3 {a} {b} {c}");
            }
            base += p.mesh.positions.len();
        }
        out.extend_from_slice(body.as_bytes());
    } else {
        out.reserve(vertices * 15 + faces * 13);
        for p in parts {
            let rgb = color_of(colors, p.instance.part);
            for v in &p.mesh.positions {
                for x in [v.x, v.y, v.z] {
                    out.extend_from_slice(&(x as f32).to_le_bytes());
                }
                out.extend_from_slice(&rgb);
            }
        }
        let mut base = 0u32;
        for p in parts {
            for t in &p.mesh.triangles {
                out.push(3);
                for i in t {
                    out.extend_from_slice(&((i + base) as i32).to_le_bytes());
                }
            }
            base += p.mesh.positions.len() as u32;
        }
    }
    Ok(out)
}
