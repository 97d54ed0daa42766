//! Binary glTF 2.0 (.glb) writer: one mesh and node per part instance (positions, normals,
//! indices), one material per part.
//!
//! The scene has one root node (the shape) whose children mirror the hierarchy: adjacency and
//! symmetry nodes become group nodes, part instances mesh nodes under their group (implied
//! copies under the symmetry group that implies them). `extras` carry what [`crate::io::glb`]
//! needs to rebuild the shape exactly. Vertices are in shape (world) coordinates, so every node
//! transform is the identity.
//!
//! Boxes get flat normals (4 vertices per face); part meshes keep their shared vertices with
//! area-weighted smooth normals.

use super::{color_of, instance_name, PlacedPart, Rgb};
use crate::error::{Error, Result};
use crate::geom::Vec3;
use crate::structure::{Node, Shape};
use gltf_json as json;
use json::validation::{Checked::Valid, USize64};
use std::collections::BTreeMap;

const GLB_MAGIC: &[u8; 4] = b"glTF";
const CHUNK_JSON: u32 = 0x4E4F_534A;
const CHUNK_BIN: u32 = 0x004E_4942;

/// Vertex arrays of one instance as glTF wants them.
struct Arrays {
    positions: Vec<[f32; 3]>,
    normals: Vec<[f32; 3]>,
    indices: Vec<u32>,
}

fn unit_f32(n: Vec3) -> [f32; 3] {
    let len = n.norm();
    if len > 1e-300 && len.is_finite() {
        let u = n / len;
        [u.x as f32, u.y as f32, u.z as f32]
    } else {
        [0.0, 0.0, 1.0] // the spec wants unit normals even where a face is degenerate
    }
}

fn f32s(v: &Vec3) -> [f32; 3] {
    [v.x as f32, v.y as f32, v.z as f32]
}

fn arrays(p: &PlacedPart) -> Arrays {
    let m = &p.mesh;
    if !p.from_mesh {
        // Box: triangles come in quad pairs (a, b, c), (c, d, a); give each face its own vertices.
        let mut a = Arrays {
            positions: Vec::with_capacity(24),
            normals: Vec::with_capacity(24),
            indices: Vec::with_capacity(36),
        };
        for (f, pair) in m.triangles.chunks(2).enumerate() {
            let [q0, q1, q2] = pair[0];
            let q3 = pair.get(1).map_or(q0, |t| t[1]);
            let n = unit_f32(m.face_normal(2 * f));
            let base = a.positions.len() as u32;
            for q in [q0, q1, q2, q3] {
                a.positions.push(f32s(&m.positions[q as usize]));
                a.normals.push(n);
            }
            a.indices.extend([0, 1, 2, 2, 3, 0].map(|i| base + i));
        }
        return a;
    }
    let mut normals = vec![Vec3::zeros(); m.positions.len()];
    for (t, tri) in m.triangles.iter().enumerate() {
        let n = m.face_normal(t);
        for &i in tri {
            normals[i as usize] += n;
        }
    }
    Arrays {
        positions: m.positions.iter().map(f32s).collect(),
        normals: normals.into_iter().map(unit_f32).collect(),
        indices: m.triangles.iter().flatten().copied().collect(),
    }
}

fn srgb_to_linear(c: u8) -> f32 {
    let c = c as f32 / 255.0;
    if c <= 0.04045 {
        c / 12.92
    } else {
        ((c + 0.055) / 1.055).powf(2.4)
    }
}

fn push_view(
    root: &mut json::Root,
    buffer: json::Index<json::Buffer>,
    bin: &mut Vec<u8>,
    bytes: &[u8],
    target: json::buffer::Target,
) -> json::Index<json::buffer::View> {
    let offset = bin.len();
    bin.extend_from_slice(bytes);
    while !bin.len().is_multiple_of(4) {
        bin.push(0);
    }
    root.push(json::buffer::View {
        buffer,
        byte_length: USize64::from(bytes.len()),
        byte_offset: Some(USize64::from(offset)),
        byte_stride: None,
        extensions: None,
        extras: None,
        name: None,
        target: Some(Valid(target)),
    })
}

fn accessor(
    view: json::Index<json::buffer::View>,
    count: usize,
    component: json::accessor::ComponentType,
    type_: json::accessor::Type,
    bounds: Option<([f32; 3], [f32; 3])>,
) -> json::Accessor {
    json::Accessor {
        buffer_view: Some(view),
        byte_offset: None,
        count: USize64::from(count),
        component_type: Valid(json::accessor::GenericComponentType(component)),
        extensions: None,
        extras: None,
        type_: Valid(type_),
        min: bounds.map(|b| json::Value::from(b.0.to_vec())),
        max: bounds.map(|b| json::Value::from(b.1.to_vec())),
        name: None,
        normalized: false,
        sparse: None,
    }
}

/// The .glb file of placed parts.
pub fn to_glb(shape: &Shape, parts: &[PlacedPart], colors: &[Rgb]) -> Result<Vec<u8>> {
    use json::accessor::{ComponentType, Type};
    use json::buffer::Target;
    super::ensure_f32_range(shape, parts)?;
    let mut root = json::Root {
        asset: json::Asset {
            generator: Some(format!("scores {}", env!("CARGO_PKG_VERSION"))),
            ..Default::default()
        },
        ..Default::default()
    };
    let buffer = root.push(json::Buffer {
        byte_length: USize64(0), // set below
        extensions: None,
        extras: None,
        name: None,
        uri: None,
    });
    let materials: Vec<json::Index<json::Material>> = (0..shape.parts.len())
        .map(|p| {
            let [r, g, b] = color_of(colors, p).map(srgb_to_linear);
            root.push(json::Material {
                name: Some(format!("part{p}")),
                pbr_metallic_roughness: json::material::PbrMetallicRoughness {
                    base_color_factor: json::material::PbrBaseColorFactor([r, g, b, 1.0]),
                    metallic_factor: json::material::StrengthFactor(0.0),
                    roughness_factor: json::material::StrengthFactor(0.8),
                    ..Default::default()
                },
                ..Default::default()
            })
        })
        .collect();
    let mut bin: Vec<u8> = Vec::new();
    let mut nodes = Vec::with_capacity(parts.len());
    let mut leaf_of = vec![None; shape.parts.len()];
    if let Some(h) = &shape.hierarchy {
        for (id, n) in h.nodes.iter().enumerate() {
            if let Node::Leaf { part } = n {
                if let Some(slot) = leaf_of.get_mut(*part) {
                    *slot = Some(id);
                }
            }
        }
    }
    for p in parts {
        let a = arrays(p);
        if a.positions.is_empty() || a.indices.is_empty() {
            return Err(Error::invalid(
                format!("shape {} part {}", shape.id, p.instance.part),
                "has no triangles to export",
            ));
        }
        let mut lo = [f32::INFINITY; 3];
        let mut hi = [f32::NEG_INFINITY; 3];
        for v in &a.positions {
            for k in 0..3 {
                lo[k] = lo[k].min(v[k]);
                hi[k] = hi[k].max(v[k]);
            }
        }
        let pos_bytes: Vec<u8> = a
            .positions
            .iter()
            .flatten()
            .flat_map(|x| x.to_le_bytes())
            .collect();
        let nrm_bytes: Vec<u8> = a.normals.iter().flatten().flat_map(|x| x.to_le_bytes()).collect();
        let idx_bytes: Vec<u8> = a.indices.iter().flat_map(|x| x.to_le_bytes()).collect();
        let pv = push_view(&mut root, buffer, &mut bin, &pos_bytes, Target::ArrayBuffer);
        let nv = push_view(&mut root, buffer, &mut bin, &nrm_bytes, Target::ArrayBuffer);
        let iv = push_view(
            &mut root,
            buffer,
            &mut bin,
            &idx_bytes,
            Target::ElementArrayBuffer,
        );
        let n = a.positions.len();
        let pa = root.push(accessor(pv, n, ComponentType::F32, Type::Vec3, Some((lo, hi))));
        let na = root.push(accessor(nv, n, ComponentType::F32, Type::Vec3, None));
        let ia = root.push(accessor(
            iv,
            a.indices.len(),
            ComponentType::U32,
            Type::Scalar,
            None,
        ));
        let name = instance_name(shape, &p.instance);
        let mesh = root.push(json::Mesh {
            extensions: None,
            extras: None,
            name: Some(name.clone()),
            primitives: vec![json::mesh::Primitive {
                attributes: BTreeMap::from([
                    (Valid(json::mesh::Semantic::Positions), pa),
                    (Valid(json::mesh::Semantic::Normals), na),
                ]),
                extensions: None,
                extras: None,
                indices: Some(ia),
                material: Some(materials[p.instance.part]),
                mode: Valid(json::mesh::Mode::Triangles),
                targets: None,
            }],
            weights: None,
        });
        nodes.push(root.push(json::Node {
            mesh: Some(mesh),
            name: Some(name),
            extras: raw(part_extras(shape, p, &leaf_of)),
            ..Default::default()
        }));
    }
    root.buffers[0].byte_length = USize64::from(bin.len());
    let children = node_tree(&mut root, shape, parts, &nodes)?;
    let category = shape.category.clone();
    let top = root.push(json::Node {
        name: Some(shape.id.clone()),
        children: Some(children),
        extras: raw(serde_json::json!({
            "format": crate::io::glb::EXTRAS_FORMAT,
            "version": crate::io::glb::EXTRAS_VERSION,
            "id": shape.id,
            "category": category,
            "parts": shape.parts.len(),
            "hierarchy_root": shape.hierarchy.as_ref().map(|h| h.root),
        })),
        ..Default::default()
    });
    let scene = root.push(json::Scene {
        extensions: None,
        extras: None,
        name: Some(shape.id.clone()),
        nodes: vec![top],
    });
    root.scene = Some(scene);
    let text = json::serialize::to_string(&root)
        .map_err(|e| Error::invalid(format!("shape {}", shape.id), format!("glTF JSON: {e}")))?;
    glb_container(text.into_bytes(), bin)
        .ok_or_else(|| Error::invalid(format!("shape {}", shape.id), "too large for a .glb file (4 GiB)"))
}

fn raw(v: serde_json::Value) -> Option<Box<serde_json::value::RawValue>> {
    serde_json::value::to_raw_value(&v).ok()
}

/// `extras` of a part instance's mesh node.
fn part_extras(shape: &Shape, p: &PlacedPart, leaf_of: &[Option<usize>]) -> serde_json::Value {
    let part = &shape.parts[p.instance.part];
    let own = p.instance.instance == 0;
    serde_json::json!({
        "part": p.instance.part,
        "instance": p.instance.instance,
        "leaf": if own { leaf_of.get(p.instance.part).copied().flatten() } else { None },
        "label": part.label,
        "box": part.obb.to_params().to_vec(),
        "provenance": part.provenance,
        "mesh": part.mesh,
        "from_mesh": p.from_mesh,
    })
}

/// Adds the group nodes of the hierarchy above the mesh nodes `nodes` (one per entry of
/// `parts`) and returns the root's children. Flat shapes: the mesh nodes themselves.
fn node_tree(
    root: &mut json::Root,
    shape: &Shape,
    parts: &[PlacedPart],
    nodes: &[json::Index<json::Node>],
) -> Result<Vec<json::Index<json::Node>>> {
    let Some(h) = &shape.hierarchy else {
        return Ok(nodes.to_vec());
    };
    let by_instance: std::collections::HashMap<(usize, u32), json::Index<json::Node>> = parts
        .iter()
        .zip(nodes)
        .map(|(p, &n)| ((p.instance.part, p.instance.instance), n))
        .collect();
    let missing = |part: usize, instance: u32| {
        Error::invalid(
            format!("shape {} part {part}", shape.id),
            format!("instance {instance} of the hierarchy was not placed"),
        )
    };
    // Final instance number = local number (within a subtree) times the counts of the groups
    // with implied instances above it.
    let mut mult = vec![1u32; h.nodes.len()];
    let order = h.post_order();
    for &id in order.iter().rev() {
        let m = mult[id];
        match &h.nodes[id] {
            Node::Leaf { .. } => {}
            Node::Adj { left, right } => {
                mult[*left] = m;
                mult[*right] = m;
            }
            Node::Sym {
                child,
                symmetry,
                copies,
            } => {
                mult[*child] = if copies.is_empty() {
                    m * symmetry.count()
                } else {
                    m
                }
            }
        }
    }
    let mut under: Vec<Vec<(usize, u32)>> = vec![Vec::new(); h.nodes.len()];
    let mut gl: Vec<Option<json::Index<json::Node>>> = vec![None; h.nodes.len()];
    for id in order {
        let (node, local) = match &h.nodes[id] {
            Node::Leaf { part } => {
                let n = by_instance
                    .get(&(*part, 0))
                    .copied()
                    .ok_or_else(|| missing(*part, 0))?;
                (n, vec![(*part, 0)])
            }
            Node::Adj { left, right } => {
                let kids = [gl[*left], gl[*right]].into_iter().flatten().collect();
                let n = root.push(json::Node {
                    name: Some(format!("adj_{id}")),
                    children: Some(kids),
                    extras: raw(serde_json::json!({ "node": id, "type": "adj" })),
                    ..Default::default()
                });
                let mut v = std::mem::take(&mut under[*left]);
                v.append(&mut under[*right]);
                (n, v)
            }
            Node::Sym {
                child,
                symmetry,
                copies,
            } => {
                let gen = std::mem::take(&mut under[*child]);
                let mut kids: Vec<_> = gl[*child].into_iter().collect();
                let mut v = gen.clone();
                if copies.is_empty() {
                    let count = symmetry.count();
                    for g in &mut v {
                        g.1 *= count; // the generator is instance 0 of this group
                    }
                    for k in 1..count {
                        for &(part, inst) in &gen {
                            let local = inst * count + k;
                            let fin = local * mult[id];
                            kids.push(
                                by_instance
                                    .get(&(part, fin))
                                    .copied()
                                    .ok_or_else(|| missing(part, fin))?,
                            );
                            v.push((part, local));
                        }
                    }
                } else {
                    for &part in copies {
                        kids.push(
                            by_instance
                                .get(&(part, 0))
                                .copied()
                                .ok_or_else(|| missing(part, 0))?,
                        );
                        v.push((part, 0));
                    }
                }
                let n = root.push(json::Node {
                    name: Some(format!("sym_{id}_{}", symmetry.kind_name())),
                    children: Some(kids),
                    extras: raw(serde_json::json!({
                        "node": id,
                        "type": "sym",
                        "symmetry": symmetry,
                        "copies": copies,
                    })),
                    ..Default::default()
                });
                (n, v)
            }
        };
        gl[id] = Some(node);
        under[id] = local;
    }
    Ok(gl[h.root].into_iter().collect())
}

/// Wraps JSON and binary chunks in the GLB container: 12-byte header, then chunks whose
/// lengths are padded to 4 bytes (JSON with spaces, binary with zeros).
fn glb_container(mut json: Vec<u8>, mut bin: Vec<u8>) -> Option<Vec<u8>> {
    while !json.len().is_multiple_of(4) {
        json.push(b' ');
    }
    while !bin.len().is_multiple_of(4) {
        bin.push(0);
    }
    let total = 12 + 8 + json.len() + if bin.is_empty() { 0 } else { 8 + bin.len() };
    let total = u32::try_from(total).ok()?;
    let mut out = Vec::with_capacity(total as usize);
    out.extend_from_slice(GLB_MAGIC);
    out.extend_from_slice(&2u32.to_le_bytes());
    out.extend_from_slice(&total.to_le_bytes());
    out.extend_from_slice(&(json.len() as u32).to_le_bytes());
    out.extend_from_slice(&CHUNK_JSON.to_le_bytes());
    out.extend_from_slice(&json);
    if !bin.is_empty() {
        out.extend_from_slice(&(bin.len() as u32).to_le_bytes());
        out.extend_from_slice(&CHUNK_BIN.to_le_bytes());
        out.extend_from_slice(&bin);
    }
    Some(out)
}
