//! glTF 2.0 reader (`.glb`, or `.gltf` with `.bin` files or `data:` buffers) and the importer
//! `scores import glb`.
//!
//! Files written by `scores export x.glb` carry our `extras` (see [`EXTRAS_FORMAT`] and
//! docs/format.md) and are rebuilt exactly: parts, boxes, labels, provenance, hierarchy and part
//! meshes. Any other file becomes one part per mesh node: the scene graph is walked with world
//! transforms applied (glTF is Y-up like our shapes, so nothing is turned), the primitives of a
//! mesh are merged (triangles, strips and fans; points and lines are skipped with a note), the
//! label is the node's name or else its mesh's, boxes are fitted to the meshes and the hierarchy
//! comes from our builder.

use super::dataset::safe_id;
use super::obj::{obj_string, write_file_dataset, PreparedShape};
use super::{ImportOptions, ImportReport};
use crate::error::{read_file, Error, Result};
use crate::geom::fit::fit_mesh;
use crate::geom::{Mesh, Obb, Symmetry};
use crate::structure::builder::{try_build_hierarchy, BuildOptions};
use crate::structure::hierarchy::MAX_DEPTH;
use crate::structure::shape::MAX_PARTS;
use crate::structure::{Hierarchy, Node, Part, Provenance, Shape};
use nalgebra::Matrix4;
use serde::Deserialize;
use std::collections::HashSet;
use std::path::{Path, PathBuf};

/// Value of `format` in the root node's `extras` of files we write.
pub const EXTRAS_FORMAT: &str = "scores-glb";
/// Version of that `extras` layout; files of a later version are refused.
pub const EXTRAS_VERSION: u32 = 1;
/// Most nodes a scene walk visits (more is a crafted file, not a shape).
pub const MAX_NODES: usize = 200_000;
/// Most levels of nested nodes (our files have the hierarchy's depth plus two).
pub const MAX_NODE_DEPTH: usize = MAX_DEPTH + 2;
/// Most triangles read from one file, over all parts.
pub const MAX_TRIANGLES: usize = 50_000_000;

/// A shape read from a glTF file, with the mesh of each part (`None` for parts stored as
/// boxes).
#[derive(Debug, Clone)]
pub struct GltfShape {
    /// The shape; part mesh paths as stored in the file (ours) or `None` (others).
    pub shape: Shape,
    /// Each part's own mesh in shape coordinates, by part index.
    pub meshes: Vec<Option<Mesh>>,
    /// Whether the file carried our extras (and so was rebuilt exactly).
    pub exact: bool,
    /// Things skipped (points, lines, empty meshes), for the user.
    pub notes: Vec<String>,
}

/// Root node `extras` of our files.
#[derive(Deserialize)]
struct RootExtras {
    format: String,
    version: u32,
    id: String,
    #[serde(default)]
    category: Option<String>,
    parts: usize,
    #[serde(default)]
    hierarchy_root: Option<usize>,
}

/// Part instance node `extras`.
#[derive(Deserialize)]
struct PartExtras {
    part: usize,
    instance: u32,
    #[serde(default)]
    leaf: Option<usize>,
    #[serde(default)]
    label: Option<String>,
    #[serde(rename = "box")]
    params: [f64; 12],
    #[serde(default)]
    provenance: Option<Provenance>,
    #[serde(default)]
    mesh: Option<String>,
    #[serde(default)]
    from_mesh: bool,
}

/// Group node `extras`.
#[derive(Deserialize)]
struct GroupExtras {
    node: usize,
    #[serde(rename = "type")]
    kind: String,
    #[serde(default)]
    symmetry: Option<Symmetry>,
    #[serde(default)]
    copies: Vec<usize>,
}

/// Reads a `.glb` or `.gltf` file; the shape id is the file stem (ours: the stored id).
pub fn read_gltf(path: impl AsRef<Path>) -> Result<GltfShape> {
    let path = path.as_ref();
    let bytes = read_file(path)?;
    let stem = path.file_stem().and_then(|s| s.to_str()).unwrap_or("shape");
    parse_gltf(&bytes, path, &safe_id(stem)).map_err(|e| e.in_file(path))
}

/// Parses glTF bytes; `path` names the file in errors and locates external buffers; `id` names
/// a shape without our extras.
pub fn parse_gltf(bytes: &[u8], path: &Path, id: &str) -> Result<GltfShape> {
    let ctx = || path.display().to_string();
    let bad = |e: gltf::Error| Error::invalid(ctx(), format!("not a valid glTF file: {e}"));
    let raw = gltf::Gltf::from_slice_without_validation(bytes).map_err(bad)?;
    // gltf-json's validation indexes POSITION accessors unchecked (1.4.1): check them first.
    let n_accessors = raw.as_json().accessors.len();
    for (m, mesh) in raw.as_json().meshes.iter().enumerate() {
        for a in mesh.primitives.iter().flat_map(|p| p.attributes.values()) {
            if a.value() >= n_accessors {
                return Err(Error::invalid(
                    ctx(),
                    format!("mesh {m} names accessor {} of {n_accessors}", a.value()),
                ));
            }
        }
    }
    let gltf = gltf::Gltf {
        blob: raw.blob,
        document: gltf::Document::from_json(raw.document.into_json()).map_err(bad)?,
    };
    let buffers = load_buffers(&gltf, path)?;
    let doc = &gltf.document;
    let scene = doc
        .default_scene()
        .or_else(|| doc.scenes().next())
        .ok_or_else(|| Error::invalid(ctx(), "the file has no scene"))?;
    let roots: Vec<gltf::Node> = scene.nodes().collect();
    if let [top] = roots.as_slice() {
        if let Some(extras) = extras_of::<RootExtras>(top) {
            if extras.format == EXTRAS_FORMAT {
                return read_ours(doc, &buffers, top, extras, path);
            }
        }
    }
    read_generic(&buffers, &roots, path, id)
}

fn extras_of<T: serde::de::DeserializeOwned>(node: &gltf::Node) -> Option<T> {
    serde_json::from_str(node.extras().as_ref()?.get()).ok()
}

/// The buffers' bytes: the GLB binary chunk, `data:` URIs, or files beside `path`.
fn load_buffers(gltf: &gltf::Gltf, path: &Path) -> Result<Vec<Vec<u8>>> {
    let ctx = || path.display().to_string();
    let mut out = Vec::new();
    for b in gltf.document.buffers() {
        let data = match b.source() {
            gltf::buffer::Source::Bin => gltf.blob.clone().ok_or_else(|| {
                Error::invalid(
                    ctx(),
                    format!("buffer {} refers to a missing binary chunk", b.index()),
                )
            })?,
            gltf::buffer::Source::Uri(uri) => {
                if let Some(rest) = uri.strip_prefix("data:") {
                    let (_, data) = rest.split_once(";base64,").ok_or_else(|| {
                        Error::invalid(
                            ctx(),
                            format!("buffer {}: only base64 data URIs are read", b.index()),
                        )
                    })?;
                    base64(data).ok_or_else(|| {
                        Error::invalid(ctx(), format!("buffer {}: bad base64 data", b.index()))
                    })?
                } else {
                    let name = percent_encoding::percent_decode_str(uri)
                        .decode_utf8_lossy()
                        .into_owned();
                    let rel = Path::new(&name);
                    if uri.contains(':')
                        || !rel.components().all(|c| {
                            matches!(c, std::path::Component::Normal(_) | std::path::Component::CurDir)
                        })
                    {
                        return Err(Error::invalid(
                            ctx(),
                            format!(
                                "buffer {} uri {uri:?} must name a file beside the glTF file",
                                b.index()
                            ),
                        ));
                    }
                    read_file(path.parent().unwrap_or(Path::new(".")).join(rel))?
                }
            }
        };
        if data.len() < b.length() {
            return Err(Error::invalid(
                ctx(),
                format!(
                    "buffer {} holds {} bytes, the file declares {}",
                    b.index(),
                    data.len(),
                    b.length()
                ),
            ));
        }
        out.push(data);
    }
    Ok(out)
}

/// Standard base64 (padding optional); `None` on a bad character.
fn base64(text: &str) -> Option<Vec<u8>> {
    let mut out = Vec::with_capacity(text.len() / 4 * 3);
    let (mut acc, mut bits) = (0u32, 0u32);
    for c in text.bytes().filter(|c| !c.is_ascii_whitespace() && *c != b'=') {
        let v = match c {
            b'A'..=b'Z' => c - b'A',
            b'a'..=b'z' => c - b'a' + 26,
            b'0'..=b'9' => c - b'0' + 52,
            b'+' | b'-' => 62,
            b'/' | b'_' => 63,
            _ => return None,
        };
        acc = (acc << 6) | u32::from(v);
        bits += 6;
        if bits >= 8 {
            bits -= 8;
            out.push((acc >> bits) as u8);
            acc &= (1 << bits) - 1;
        }
    }
    Some(out)
}

fn local_matrix(node: &gltf::Node) -> Matrix4<f64> {
    let m = node.transform().matrix();
    Matrix4::from_fn(|r, c| f64::from(m[c][r])) // glTF matrices are column-major
}

/// Every node under `roots` with its world matrix and depth, parents before children; errors on
/// a node reached twice, too many nodes or too deep a tree.
fn walk<'a>(roots: &[gltf::Node<'a>], path: &Path) -> Result<Vec<(gltf::Node<'a>, Matrix4<f64>)>> {
    let mut out = Vec::new();
    let mut seen = HashSet::new();
    let mut stack: Vec<(gltf::Node<'a>, Matrix4<f64>, usize)> = roots
        .iter()
        .rev()
        .map(|n| (n.clone(), Matrix4::identity(), 0))
        .collect();
    while let Some((node, parent, depth)) = stack.pop() {
        if !seen.insert(node.index()) {
            return Err(Error::invalid(
                path.display().to_string(),
                format!(
                    "node {} is reached twice (the scene graph must be a tree)",
                    node.index()
                ),
            ));
        }
        if depth >= MAX_NODE_DEPTH || out.len() >= MAX_NODES {
            return Err(Error::invalid(
                path.display().to_string(),
                format!("the scene graph exceeds {MAX_NODES} nodes or {MAX_NODE_DEPTH} levels"),
            ));
        }
        let world = parent * local_matrix(&node);
        let children: Vec<gltf::Node<'a>> = node.children().collect();
        for c in children.into_iter().rev() {
            stack.push((c, world, depth + 1));
        }
        out.push((node, world));
    }
    Ok(out)
}

/// The merged triangles of a node's mesh in world coordinates (`None` when it has no mesh or
/// no triangles); `budget` is the triangle allowance left.
fn node_mesh(
    node: &gltf::Node,
    world: &Matrix4<f64>,
    buffers: &[Vec<u8>],
    budget: &mut usize,
    notes: &mut Vec<String>,
    path: &Path,
) -> Result<Option<Mesh>> {
    use gltf::mesh::Mode;
    let Some(mesh) = node.mesh() else {
        return Ok(None);
    };
    let err = |m: String| {
        Error::invalid(
            path.display().to_string(),
            format!("node {} mesh {}: {m}", node.index(), mesh.index()),
        )
    };
    let mut out = Mesh {
        positions: Vec::new(),
        triangles: Vec::new(),
    };
    for prim in mesh.primitives() {
        let mode = prim.mode();
        if !matches!(mode, Mode::Triangles | Mode::TriangleStrip | Mode::TriangleFan) {
            notes.push(format!(
                "{}: node {} skips a primitive of {mode:?} (only triangles are read)",
                path.display(),
                node.index()
            ));
            continue;
        }
        for a in prim.attributes().map(|(_, a)| a).chain(prim.indices()) {
            if a.count() == 0 || a.sparse().is_some() {
                return Err(err(format!(
                    "accessor {} is empty or sparse (not supported)",
                    a.index()
                )));
            }
        }
        let reader = prim.reader(|b| buffers.get(b.index()).map(Vec::as_slice));
        let pos_accessor = prim
            .get(&gltf::Semantic::Positions)
            .ok_or_else(|| err("a primitive has no POSITION attribute".into()))?;
        let positions: Vec<[f32; 3]> = reader
            .read_positions()
            .ok_or_else(|| err("POSITION data lies outside its buffer".into()))?
            .collect();
        if positions.len() != pos_accessor.count() {
            return Err(err(format!(
                "POSITION has {} of {} vertices inside its buffer",
                positions.len(),
                pos_accessor.count()
            )));
        }
        let indices: Vec<u32> = match (reader.read_indices(), prim.indices()) {
            (Some(i), Some(acc)) => {
                let v: Vec<u32> = i.into_u32().collect();
                if v.len() != acc.count() {
                    return Err(err("indices lie outside their buffer".into()));
                }
                v
            }
            (None, Some(_)) => return Err(err("indices lie outside their buffer".into())),
            _ => (0..positions.len() as u32).collect(),
        };
        if let Some(bad) = indices.iter().find(|&&i| i as usize >= positions.len()) {
            return Err(err(format!(
                "index {bad} is out of range ({} vertices)",
                positions.len()
            )));
        }
        let tris: Vec<[u32; 3]> = match mode {
            Mode::Triangles => indices.chunks_exact(3).map(|t| [t[0], t[1], t[2]]).collect(),
            Mode::TriangleStrip => (2..indices.len())
                .map(|k| {
                    let (a, b) = if k % 2 == 0 {
                        (k - 2, k - 1)
                    } else {
                        (k - 1, k - 2)
                    };
                    [indices[a], indices[b], indices[k]]
                })
                .collect(),
            _ => (2..indices.len())
                .map(|k| [indices[0], indices[k - 1], indices[k]])
                .collect(),
        };
        if tris.len() > *budget {
            return Err(err(format!("the file has more than {MAX_TRIANGLES} triangles")));
        }
        *budget -= tris.len();
        let base = out.positions.len() as u32;
        if out.positions.len() + positions.len() >= u32::MAX as usize {
            return Err(err("too many vertices".into()));
        }
        for p in &positions {
            let v = world.transform_point(&nalgebra::Point3::new(
                f64::from(p[0]),
                f64::from(p[1]),
                f64::from(p[2]),
            ));
            if v.iter().any(|x| !x.is_finite()) {
                return Err(err("a vertex is NaN or infinite".into()));
            }
            out.positions.push(v.coords);
        }
        out.triangles.extend(tris.iter().map(|t| t.map(|i| i + base)));
    }
    Ok((!out.triangles.is_empty()).then_some(out))
}

/// A file we wrote: parts from the mesh nodes of instance 0, the hierarchy from the group nodes
/// and their children.
fn read_ours(
    doc: &gltf::Document,
    buffers: &[Vec<u8>],
    top: &gltf::Node,
    root: RootExtras,
    path: &Path,
) -> Result<GltfShape> {
    let err = |m: String| Error::invalid(path.display().to_string(), m);
    if root.version > EXTRAS_VERSION {
        return Err(err(format!(
            "scores extras version {} is newer than this reader ({EXTRAS_VERSION})",
            root.version
        )));
    }
    if root.parts == 0 || root.parts > MAX_PARTS {
        return Err(err(format!("part count {} must be 1 to {MAX_PARTS}", root.parts)));
    }
    let n_nodes = doc.nodes().count();
    let nodes = walk(std::slice::from_ref(top), path)?;
    let mut parts: Vec<Option<Part>> = vec![None; root.parts];
    let mut meshes: Vec<Option<Mesh>> = vec![None; root.parts];
    let mut notes = Vec::new();
    let mut budget = MAX_TRIANGLES;
    // Hierarchy id of each glTF node (groups: `node`, own part instances: `leaf`).
    let mut hid: Vec<Option<usize>> = vec![None; n_nodes];
    let mut arena: Vec<Option<Node>> = Vec::new();
    let mut groups = Vec::new();
    let set = |arena: &mut Vec<Option<Node>>, id: usize, node: Node| -> Result<()> {
        if id >= n_nodes {
            return Err(err(format!("hierarchy node id {id} exceeds the node count")));
        }
        if arena.len() <= id {
            arena.resize(id + 1, None);
        }
        if arena[id].replace(node).is_some() {
            return Err(err(format!("hierarchy node {id} appears twice")));
        }
        Ok(())
    };
    for (node, world) in nodes.iter().skip(1) {
        let what = || format!("node {} ({:?})", node.index(), node.name().unwrap_or(""));
        if node.mesh().is_some() {
            let e: PartExtras =
                extras_of(node).ok_or_else(|| err(format!("{} has no scores part extras", what())))?;
            if e.part >= root.parts {
                return Err(err(format!("{}: part {} is out of range", what(), e.part)));
            }
            if e.instance != 0 {
                continue;
            }
            if parts[e.part].is_some() {
                return Err(err(format!("{}: part {} appears twice", what(), e.part)));
            }
            let obb = Obb::from_params(&e.params).map_err(|x| err(format!("{}: bad box: {x}", what())))?;
            if e.from_mesh {
                meshes[e.part] = node_mesh(node, world, buffers, &mut budget, &mut notes, path)?;
            }
            if let Some(leaf) = e.leaf {
                set(&mut arena, leaf, Node::Leaf { part: e.part })?;
                hid[node.index()] = Some(leaf);
            }
            parts[e.part] = Some(Part {
                obb,
                label: e.label,
                mesh: e.mesh,
                provenance: e.provenance,
            });
        } else {
            let e: GroupExtras =
                extras_of(node).ok_or_else(|| err(format!("{} has no scores group extras", what())))?;
            hid[node.index()] = Some(e.node);
            groups.push((node.clone(), e));
        }
    }
    for (node, e) in groups {
        let kids: Vec<Option<usize>> = node.children().map(|c| hid[c.index()]).collect();
        let h = match (e.kind.as_str(), kids.as_slice()) {
            ("adj", [Some(left), Some(right)]) => Node::Adj {
                left: *left,
                right: *right,
            },
            ("sym", [Some(child), ..]) => Node::Sym {
                child: *child,
                symmetry: e
                    .symmetry
                    .ok_or_else(|| err(format!("group node {} has no symmetry", node.index())))?
                    .validated()?,
                copies: e.copies,
            },
            (kind, _) => {
                return Err(err(format!(
                    "group node {} ({kind}) does not have the children its kind needs",
                    node.index()
                )))
            }
        };
        set(&mut arena, e.node, h)?;
    }
    let parts: Vec<Part> = parts
        .into_iter()
        .enumerate()
        .map(|(k, p)| p.ok_or_else(|| err(format!("part {k} has no node of its own"))))
        .collect::<Result<_>>()?;
    let hierarchy = match root.hierarchy_root {
        None if arena.is_empty() => None,
        None => return Err(err("group nodes but no hierarchy root".into())),
        Some(r) => Some(Hierarchy {
            root: r,
            nodes: arena
                .into_iter()
                .enumerate()
                .map(|(k, n)| n.ok_or_else(|| err(format!("hierarchy node {k} is missing"))))
                .collect::<Result<_>>()?,
        }),
    };
    let mut shape = Shape::new(root.id, parts, hierarchy);
    shape.category = root.category;
    shape.validate().map_err(|e| e.in_file(path))?;
    Ok(GltfShape {
        shape,
        meshes,
        exact: true,
        notes,
    })
}

/// Any other file: one part per mesh node.
fn read_generic(buffers: &[Vec<u8>], roots: &[gltf::Node], path: &Path, id: &str) -> Result<GltfShape> {
    let nodes = walk(roots, path)?;
    let mut notes = Vec::new();
    let mut budget = MAX_TRIANGLES;
    let mut parts = Vec::new();
    let mut meshes = Vec::new();
    for (node, world) in &nodes {
        let Some(mesh) = node_mesh(node, world, buffers, &mut budget, &mut notes, path)? else {
            continue;
        };
        if parts.len() >= MAX_PARTS {
            return Err(Error::invalid(
                path.display().to_string(),
                format!("more than {MAX_PARTS} mesh nodes"),
            ));
        }
        let k = parts.len();
        let obb = fit_mesh(&mesh).map_err(|e| {
            Error::invalid(
                path.display().to_string(),
                format!("node {}: cannot fit a box: {e}", node.index()),
            )
        })?;
        let label = node
            .name()
            .or_else(|| node.mesh().and_then(|m| m.name()))
            .map(str::to_string);
        parts.push(Part {
            obb,
            label,
            mesh: None,
            provenance: Some(Provenance {
                shape: id.to_string(),
                part: k,
            }),
        });
        meshes.push(Some(mesh));
    }
    if parts.is_empty() {
        return Err(Error::invalid(
            path.display().to_string(),
            "the scene has no triangle meshes",
        ));
    }
    let boxes: Vec<Obb> = parts.iter().map(|p| p.obb).collect();
    let hierarchy = try_build_hierarchy(&boxes, &BuildOptions::default()).map_err(|e| e.in_file(path))?;
    let shape = Shape::new(id, parts, Some(hierarchy));
    shape.validate().map_err(|e| e.in_file(path))?;
    Ok(GltfShape {
        shape,
        meshes,
        exact: false,
        notes,
    })
}

/// Imports `.glb` / `.gltf` files: `input` is one file or a folder of them (not recursive). One
/// shape per file; part meshes go to `shapes/<id>/part_K.obj`. `opts.category` labels shapes
/// without a category. Unreadable files are listed in `index.skipped`.
pub fn import(input: &Path, out: &Path, opts: &ImportOptions) -> Result<ImportReport> {
    let mut notes = Vec::new();
    let mut exact = 0;
    let results = gltf_files(input)?
        .into_iter()
        .map(|f| {
            let r = read_gltf(&f)
                .and_then(|g| prepared(g, opts))
                .map(|(p, (was_exact, n))| {
                    exact += usize::from(was_exact);
                    notes.extend(n);
                    p
                });
            (f, r)
        })
        .collect();
    write_file_dataset(
        input,
        out,
        "glb",
        opts,
        results,
        notes,
        &|files, ok, skipped, _| {
            format!("{files} glTF files: {ok} shapes imported ({exact} rebuilt exactly from scores extras), {skipped} skipped")
        },
    )
}

/// The shape with its meshes named `<id>/part_K.obj`, ready to write.
fn prepared(g: GltfShape, opts: &ImportOptions) -> Result<(PreparedShape, (bool, Vec<String>))> {
    let mut shape = g.shape;
    crate::io::dataset::check_id(&shape.id)?;
    if shape.category.is_none() {
        shape.category = opts.category.clone();
    }
    let mut meshes = Vec::new();
    for (k, (part, mesh)) in shape.parts.iter_mut().zip(&g.meshes).enumerate() {
        part.mesh = mesh.as_ref().map(|m| {
            let file = format!("part_{k}.obj");
            meshes.push((file.clone(), obj_string(m)));
            format!("{}/{file}", shape.id)
        });
    }
    Ok((PreparedShape { shape, meshes }, (g.exact, g.notes)))
}

/// The files to import: the input itself, or the folder's `.glb` / `.gltf` files by name.
fn gltf_files(input: &Path) -> Result<Vec<PathBuf>> {
    let meta = std::fs::metadata(input).map_err(|e| Error::io(input, e))?;
    if meta.is_file() {
        return Ok(vec![input.to_path_buf()]);
    }
    let mut files: Vec<PathBuf> = std::fs::read_dir(input)
        .map_err(|e| Error::io(input, e))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.is_file()
                && p.extension()
                    .is_some_and(|x| x.eq_ignore_ascii_case("glb") || x.eq_ignore_ascii_case("gltf"))
        })
        .collect();
    files.sort();
    if files.is_empty() {
        return Err(Error::invalid(
            input.display().to_string(),
            "the folder holds no .glb or .gltf files",
        ));
    }
    Ok(files)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn base64_decodes_with_and_without_padding() {
        assert_eq!(base64("aGVsbG8=").unwrap(), b"hello");
        assert_eq!(base64("aGVsbG8").unwrap(), b"hello");
        assert_eq!(base64("AAEC").unwrap(), vec![0, 1, 2]);
        assert!(base64("a*b").is_none());
    }

    #[test]
    fn garbage_is_an_error_naming_the_file() {
        let e = parse_gltf(b"glTF\x02\0\0\0\xff\xff\xff\xff", Path::new("x.glb"), "x").unwrap_err();
        assert!(e.to_string().contains("x.glb"), "{e}");
        let e = parse_gltf(b"{\"asset\":{\"version\":\"2.0\"}}", Path::new("y.gltf"), "y").unwrap_err();
        assert!(e.to_string().contains("no scene"), "{e}");
    }
}
