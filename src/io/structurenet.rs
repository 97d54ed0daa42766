//! StructureNet's hierarchy JSON (Mo et al. 2019, the `*_hier/<anno_id>.json` files of its
//! PartNet release): an n-ary tree of nodes `{id, label, box, children, edges}`. `box` is the
//! same 12 numbers as [`Obb::to_params`]; a node without `children` is a leaf; `edges` relate
//! a node's children by index (`ADJ`, `ROT_SYM`, `TRANS_SYM`, `REF_SYM`, sym edges with
//! `params`).
//!
//! Export ([`to_structurenet`]) mirrors our binary hierarchy: an adjacency node becomes a node
//! with two children and an `ADJ` edge; a symmetry node becomes a node whose children are the
//! generator and one subtree per instance (implied instances made real boxes), with a sym edge
//! from the generator (child 0) to each instance. Internal boxes are the axis-aligned bounds of
//! their subtree; the root is labelled with the category. Our extra keys (`scores` on nodes,
//! `scores_shape` on the root) let [`from_structurenet`] rebuild the shape exactly; StructureNet's
//! loader ignores unknown node keys.
//!
//! Import of files without our keys: leaves become parts in depth-first order, labelled with
//! their label path below the root (StructureNet's `full_label` without the category, e.g.
//! `chair_base/regular_leg_base/leg`); the root label is the category. The binary hierarchy is
//! built node by node, bottom-up: children linked by sym edges become one symmetry node with
//! explicit copies when [`detect_symmetry_groups`] finds a single group covering all of them;
//! the remaining children are joined by our builder ([`try_build_hierarchy`]) over their boxes.
//! If the result does not validate, the builder runs over all leaves instead.
//!
//! Nothing here recurses on the file's tree. JSON nesting is limited by serde_json (128 levels,
//! about 60 tree levels), so export refuses hierarchies more than [`MAX_TREE_DEPTH`] levels deep.

use super::dataset::{safe_id, split_for, DatasetWriter, Split};
use super::{ImportOptions, ImportReport};
use crate::error::{read_text, Error, Result};
use crate::geom::obb::MIN_LENGTH;
use crate::geom::{Obb, Symmetry, Vec3};
use crate::structure::builder::{detect_symmetry_groups, try_build_hierarchy, BuildOptions};
use crate::structure::shape::MAX_PARTS;
use crate::structure::{Hierarchy, Node, NodeId, NodeType, Part, Provenance, Shape};
use nalgebra::Matrix3;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use serde_json::{json, Map, Value};
use std::collections::{BTreeMap, HashMap, HashSet};
use std::path::{Path, PathBuf};
use std::rc::Rc;

/// Value of `scores_shape.format` in the files we write.
pub const FORMAT: &str = "scores-structurenet";
/// Version of our extra keys.
pub const VERSION: u32 = 1;
/// Most levels of the n-ary tree we write (JSON readers limit nesting; serde_json to 128).
pub const MAX_TREE_DEPTH: usize = 60;
/// Most nodes a file may have (implied copies included).
pub const MAX_NODES: usize = 200_000;

/// The four edge types of StructureNet.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EdgeType {
    /// Adjacent parts.
    Adj,
    /// Rotational symmetry.
    RotSym,
    /// Translational symmetry.
    TransSym,
    /// Reflective symmetry.
    RefSym,
}

impl EdgeType {
    /// The name in the file: `ADJ`, `ROT_SYM`, `TRANS_SYM` or `REF_SYM`.
    pub fn name(self) -> &'static str {
        match self {
            EdgeType::Adj => "ADJ",
            EdgeType::RotSym => "ROT_SYM",
            EdgeType::TransSym => "TRANS_SYM",
            EdgeType::RefSym => "REF_SYM",
        }
    }

    fn parse(s: &str) -> Option<EdgeType> {
        [
            EdgeType::Adj,
            EdgeType::RotSym,
            EdgeType::TransSym,
            EdgeType::RefSym,
        ]
        .into_iter()
        .find(|t| t.name() == s)
    }

    fn of(s: &Symmetry) -> EdgeType {
        match s {
            Symmetry::Reflect { .. } => EdgeType::RefSym,
            Symmetry::Rotate { .. } => EdgeType::RotSym,
            Symmetry::Translate { .. } => EdgeType::TransSym,
        }
    }
}

/// `scores_shape` on the root: what the whole shape needs.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct ShapeMeta {
    format: String,
    version: u32,
    id: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    category: Option<String>,
    parts: usize,
    /// Id of the root of our hierarchy; `None` for a flat shape.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    root: Option<NodeId>,
    /// Number of nodes of our hierarchy.
    nodes: usize,
}

/// `scores` on a node: which node of our hierarchy and which part it stands for.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct NodeMeta {
    /// Id of our hierarchy node this node mirrors (absent inside instance subtrees).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    node: Option<NodeId>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    kind: Option<NodeType>,
    /// The exact group of a symmetry node.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    symmetry: Option<Symmetry>,
    /// Explicit copies of a symmetry node, as in [`Node::Sym`].
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    copies: Vec<usize>,
    /// The part a leaf is (absent on implied copies).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    part: Option<usize>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    label: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    mesh: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    provenance: Option<Provenance>,
    /// Root of the subtree of instance `k` of the parent symmetry node.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    instance: Option<u32>,
    /// An implied symmetry copy (not a part of ours).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    implied: bool,
}

type Affine = (Matrix3<f64>, Vec3);

fn compose(a: &Option<Affine>, b: &Affine) -> Affine {
    match a {
        None => *b,
        Some((m, t)) => (m * b.0, m * b.1 + t),
    }
}

/// Where a subtree is emitted: parts renamed by `map` (explicit copies), boxes moved by
/// `boxes` (implied copies), symmetry groups moved by `frame` (for the edge parameters).
struct Ctx {
    map: HashMap<usize, usize>,
    boxes: Option<Affine>,
    frame: Option<Affine>,
    implied: bool,
    /// Outside every instance subtree: nodes mirror our hierarchy nodes.
    main: bool,
}

impl Ctx {
    fn part(&self, p: usize) -> usize {
        self.map.get(&p).copied().unwrap_or(p)
    }
}

enum Edges {
    None,
    Adj,
    Sym(Symmetry),
}

struct OutNode {
    label: Option<String>,
    leaf_box: Option<Obb>,
    children: Vec<usize>,
    edges: Edges,
    meta: NodeMeta,
}

/// The StructureNet JSON of a shape (see the module docs for the mapping). Errors when the
/// shape is invalid or its tree would be more than [`MAX_TREE_DEPTH`] levels deep.
pub fn to_structurenet(shape: &Shape) -> Result<Value> {
    shape.validate()?;
    let ctx_shape = format!("shape {}", shape.id);
    let mut out: Vec<OutNode> = Vec::new();
    let part_leaf = |p: usize, meta: NodeMeta| -> OutNode {
        let part = &shape.parts[p];
        OutNode {
            label: Some(part.label.clone().unwrap_or_else(|| "part".into())),
            leaf_box: Some(part.obb),
            children: Vec::new(),
            edges: Edges::None,
            meta,
        }
    };
    let part_meta = |p: usize| -> NodeMeta {
        let part = &shape.parts[p];
        NodeMeta {
            part: Some(p),
            label: part.label.clone(),
            mesh: part.mesh.clone(),
            provenance: part.provenance.clone(),
            ..Default::default()
        }
    };
    let empty_root = || OutNode {
        label: None,
        leaf_box: None,
        children: Vec::new(),
        edges: Edges::None,
        meta: NodeMeta::default(),
    };
    match &shape.hierarchy {
        None => {
            out.push(empty_root());
            for p in 0..shape.parts.len() {
                out.push(part_leaf(p, part_meta(p)));
                let id = out.len() - 1;
                out[0].children.push(id);
            }
        }
        Some(h) => {
            let mut stack: Vec<(NodeId, Rc<Ctx>, Option<usize>, NodeMeta)> = Vec::new();
            let root_ctx = Rc::new(Ctx {
                map: HashMap::new(),
                boxes: None,
                frame: None,
                implied: false,
                main: true,
            });
            let mut parent = None;
            if matches!(h.nodes[h.root], Node::Leaf { .. }) {
                // StructureNet's root is the whole object, never a part.
                out.push(empty_root());
                parent = Some(0);
            }
            stack.push((h.root, root_ctx, parent, NodeMeta::default()));
            while let Some((id, ctx, parent, mut meta)) = stack.pop() {
                if out.len() >= MAX_NODES {
                    return Err(Error::invalid(
                        &ctx_shape,
                        format!("would need more than {MAX_NODES} StructureNet nodes"),
                    ));
                }
                if ctx.main {
                    meta.node = Some(id);
                    meta.kind = Some(h.nodes[id].node_type());
                }
                meta.implied = ctx.implied;
                let me = out.len();
                let node = match &h.nodes[id] {
                    Node::Leaf { part } => {
                        let q = ctx.part(*part);
                        let m = if ctx.implied {
                            meta
                        } else {
                            NodeMeta {
                                node: meta.node,
                                kind: meta.kind,
                                instance: meta.instance,
                                ..part_meta(q)
                            }
                        };
                        let mut n = part_leaf(q, m);
                        if let Some((lin, off)) = &ctx.boxes {
                            n.leaf_box = n.leaf_box.map(|b| b.transformed(lin, off));
                        }
                        n
                    }
                    Node::Adj { left, right } => {
                        stack.push((*right, ctx.clone(), Some(me), NodeMeta::default()));
                        stack.push((*left, ctx.clone(), Some(me), NodeMeta::default()));
                        OutNode {
                            label: None,
                            leaf_box: None,
                            children: Vec::new(),
                            edges: Edges::Adj,
                            meta,
                        }
                    }
                    Node::Sym {
                        child,
                        symmetry,
                        copies,
                    } => {
                        if ctx.main {
                            meta.symmetry = Some(*symmetry);
                            meta.copies = copies.clone();
                        }
                        let gen = if copies.is_empty() {
                            Vec::new()
                        } else {
                            h.all_parts(*child)
                        };
                        for k in (1..symmetry.count()).rev() {
                            let s = symmetry.instance_map(k);
                            let sub = if copies.is_empty() {
                                Ctx {
                                    map: ctx.map.clone(),
                                    boxes: Some(compose(&ctx.boxes, &s)),
                                    frame: Some(compose(&ctx.frame, &s)),
                                    implied: true,
                                    main: false,
                                }
                            } else {
                                let base = (k as usize - 1) * gen.len();
                                let map = gen
                                    .iter()
                                    .enumerate()
                                    .map(|(j, &g)| (g, ctx.part(copies[base + j])))
                                    .collect();
                                Ctx {
                                    map,
                                    boxes: ctx.boxes,
                                    frame: Some(compose(&ctx.frame, &s)),
                                    implied: ctx.implied,
                                    main: false,
                                }
                            };
                            let inst = NodeMeta {
                                instance: Some(k),
                                ..Default::default()
                            };
                            stack.push((*child, Rc::new(sub), Some(me), inst));
                        }
                        stack.push((*child, ctx.clone(), Some(me), NodeMeta::default()));
                        let group = match &ctx.frame {
                            None => *symmetry,
                            Some((lin, off)) => symmetry.transformed(lin, off),
                        };
                        OutNode {
                            label: None,
                            leaf_box: None,
                            children: Vec::new(),
                            edges: Edges::Sym(group),
                            meta,
                        }
                    }
                };
                out.push(node);
                if let Some(p) = parent {
                    out[p].children.push(me);
                }
            }
        }
    }
    // Depth of the tree (pre-order arena: parents come first).
    let mut depth = vec![1usize; out.len()];
    for i in 0..out.len() {
        for &c in &out[i].children {
            depth[c] = depth[i] + 1;
        }
    }
    if let Some(d) = depth.iter().copied().max().filter(|&d| d > MAX_TREE_DEPTH) {
        return Err(Error::invalid(
            &ctx_shape,
            format!(
                "its hierarchy makes a StructureNet tree {d} levels deep; at most \
                 {MAX_TREE_DEPTH} fit the nesting JSON readers accept"
            ),
        ));
    }
    let meta = ShapeMeta {
        format: FORMAT.into(),
        version: VERSION,
        id: shape.id.clone(),
        category: shape.category.clone(),
        parts: shape.parts.len(),
        root: shape.hierarchy.as_ref().map(|h| h.root),
        nodes: shape.hierarchy.as_ref().map_or(0, |h| h.nodes.len()),
    };
    Ok(to_json(out, shape.category.as_deref(), meta))
}

/// Turns the arena into nested JSON, children first (pre-order arena: children have larger
/// indices than their parent).
fn to_json(mut out: Vec<OutNode>, category: Option<&str>, meta: ShapeMeta) -> Value {
    let n = out.len();
    let mut bounds: Vec<(Vec3, Vec3)> = vec![(Vec3::zeros(), Vec3::zeros()); n];
    let mut labels: Vec<Option<String>> = vec![None; n];
    let mut boxes: Vec<Obb> = Vec::with_capacity(n);
    boxes.resize(n, Obb::axis_aligned(Vec3::zeros(), Vec3::repeat(1.0)));
    let mut values: Vec<Option<Value>> = vec![None; n];
    for i in (0..n).rev() {
        let node = &mut out[i];
        if let Some(b) = node.leaf_box {
            bounds[i] = b.aabb();
            boxes[i] = b;
            labels[i] = node.label.clone();
        } else {
            let mut lo = Vec3::repeat(f64::INFINITY);
            let mut hi = Vec3::repeat(f64::NEG_INFINITY);
            for &c in &node.children {
                lo = lo.inf(&bounds[c].0);
                hi = hi.sup(&bounds[c].1);
            }
            bounds[i] = (lo, hi);
            boxes[i] = Obb::axis_aligned((lo + hi) * 0.5, (hi - lo).sup(&Vec3::repeat(MIN_LENGTH)));
            // An internal node takes its parts' label when they all share one.
            let first = node.children.first().and_then(|&c| labels[c].clone());
            labels[i] = first.filter(|l| node.children.iter().all(|&c| labels[c].as_ref() == Some(l)));
        }
        let mut m = Map::new();
        m.insert("id".into(), json!(i));
        let label = if i == 0 {
            category.unwrap_or("shape").to_string()
        } else {
            labels[i].clone().unwrap_or_else(|| "group".into())
        };
        m.insert("label".into(), json!(label));
        m.insert("box".into(), json!(boxes[i].to_params().to_vec()));
        if !node.children.is_empty() {
            let kids: Vec<Value> = node
                .children
                .iter()
                .map(|&c| values[c].take().unwrap_or(Value::Null))
                .collect();
            m.insert("children".into(), Value::Array(kids));
        }
        let edges = match &node.edges {
            Edges::None => Vec::new(),
            Edges::Adj => vec![json!({"part_a": 0, "part_b": 1, "type": EdgeType::Adj.name()})],
            Edges::Sym(s) => {
                let c0 = node.children.first().map_or(Vec3::zeros(), |&c| boxes[c].center);
                (1..s.count())
                    .map(|k| {
                        json!({
                            "part_a": 0,
                            "part_b": k,
                            "type": EdgeType::of(s).name(),
                            "params": sym_params(s, k, &c0),
                        })
                    })
                    .collect()
            }
        };
        if !edges.is_empty() {
            m.insert("edges".into(), Value::Array(edges));
        }
        let nm = std::mem::take(&mut node.meta);
        let nm = serde_json::to_value(&nm).unwrap_or(Value::Null);
        if nm.as_object().is_some_and(|o| !o.is_empty()) {
            m.insert("scores".into(), nm);
        }
        if i == 0 {
            m.insert(
                "scores_shape".into(),
                serde_json::to_value(&meta).unwrap_or(Value::Null),
            );
        }
        values[i] = Some(Value::Object(m));
    }
    values[0].take().unwrap_or(Value::Null)
}

/// StructureNet's sym edge parameters for instance `k`: rotation pivot, axis, angle; the
/// translation vector; the reflection's mid point between the two centres and normal.
fn sym_params(s: &Symmetry, k: u32, gen_center: &Vec3) -> Vec<f64> {
    match *s {
        Symmetry::Rotate { axis, point, count } => {
            let angle = std::f64::consts::TAU * k as f64 / count as f64;
            vec![point.x, point.y, point.z, axis.x, axis.y, axis.z, angle]
        }
        Symmetry::Translate { displacement, .. } => {
            let d = displacement * k as f64;
            vec![d.x, d.y, d.z]
        }
        Symmetry::Reflect { normal, point } => {
            let mid = gen_center - normal * normal.dot(&(gen_center - point));
            vec![mid.x, mid.y, mid.z, normal.x, normal.y, normal.z]
        }
    }
}

/// [`to_structurenet`] as pretty-printed text.
pub fn to_structurenet_string(shape: &Shape) -> Result<String> {
    let v = to_structurenet(shape)?;
    serde_json::to_string_pretty(&v).map_err(|e| Error::invalid(format!("shape {}", shape.id), e.to_string()))
}

/// One node as read from a file.
#[derive(Debug, Clone)]
struct InNode {
    label: String,
    obb: Option<[f64; 12]>,
    children: Vec<usize>,
    edges: Vec<(usize, usize, EdgeType)>,
    meta: Option<Value>,
    place: String,
}

fn num(v: &Value) -> Option<f64> {
    v.as_f64()
}

/// Parses the nested JSON into a pre-order arena, without recursion.
fn parse_tree(text: &str, path: &Path) -> Result<(Vec<InNode>, Option<Value>)> {
    let value: Value = serde_json::from_str(text).map_err(|e| {
        Error::parse(
            path,
            format!("line {} column {}", e.line(), e.column()),
            format!("not valid JSON: {e}"),
        )
    })?;
    // PartNet-style files hold the root in a one-element list.
    let root = match &value {
        Value::Array(a) if a.len() == 1 => &a[0],
        v => v,
    };
    let shape_meta = root.get("scores_shape").cloned();
    let mut nodes: Vec<InNode> = Vec::new();
    let mut stack: Vec<(&Value, Option<usize>, String)> = vec![(root, None, "root".into())];
    while let Some((v, parent, place)) = stack.pop() {
        if nodes.len() >= MAX_NODES {
            return Err(Error::parse(path, place, format!("more than {MAX_NODES} nodes")));
        }
        let obj = v
            .as_object()
            .ok_or_else(|| Error::parse(path, &place, "a node must be a JSON object"))?;
        let label = match obj.get("label") {
            Some(Value::String(s)) => s.clone(),
            Some(_) => return Err(Error::parse(path, &place, "label must be a string")),
            None => return Err(Error::parse(path, &place, "node has no label")),
        };
        let obb = match obj.get("box") {
            None | Some(Value::Null) => None,
            Some(Value::Array(a)) if a.len() == 12 => {
                let mut p = [0.0; 12];
                for (k, x) in a.iter().enumerate() {
                    p[k] = num(x)
                        .ok_or_else(|| Error::parse(path, format!("{place}.box[{k}]"), "must be a number"))?;
                }
                Some(p)
            }
            Some(_) => return Err(Error::parse(path, &place, "box must be a list of 12 numbers")),
        };
        let kids: &[Value] = match obj.get("children") {
            None | Some(Value::Null) => &[],
            Some(Value::Array(a)) => a,
            Some(_) => return Err(Error::parse(path, &place, "children must be a list")),
        };
        let mut edges = Vec::new();
        match obj.get("edges") {
            None | Some(Value::Null) => {}
            Some(Value::Array(a)) => {
                for (k, e) in a.iter().enumerate() {
                    let at = format!("{place}.edges[{k}]");
                    let idx = |key: &str| -> Result<usize> {
                        e.get(key)
                            .and_then(Value::as_u64)
                            .map(|x| x as usize)
                            .filter(|&x| x < kids.len())
                            .ok_or_else(|| {
                                Error::parse(
                                    path,
                                    &at,
                                    format!("{key} must be a child index below {}", kids.len()),
                                )
                            })
                    };
                    let (a_, b_) = (idx("part_a")?, idx("part_b")?);
                    let t = e
                        .get("type")
                        .and_then(Value::as_str)
                        .and_then(EdgeType::parse)
                        .ok_or_else(|| {
                            Error::parse(path, &at, "type must be ADJ, ROT_SYM, TRANS_SYM or REF_SYM")
                        })?;
                    edges.push((a_, b_, t));
                }
            }
            Some(_) => return Err(Error::parse(path, &place, "edges must be a list")),
        }
        let me = nodes.len();
        nodes.push(InNode {
            label,
            obb,
            children: Vec::new(),
            edges,
            meta: obj.get("scores").cloned(),
            place: place.clone(),
        });
        if let Some(p) = parent {
            nodes[p].children.push(me);
        }
        for (k, c) in kids.iter().enumerate().rev() {
            stack.push((c, Some(me), format!("{place}.children[{k}]")));
        }
    }
    Ok((nodes, shape_meta))
}

/// A box from a file: StructureNet's float32 sizes may be zero for flat parts, so sizes in
/// `[0, MIN_LENGTH)` are raised to [`MIN_LENGTH`].
fn read_box(p: &[f64; 12], path: &Path, place: &str) -> Result<Obb> {
    let mut p = *p;
    for v in &mut p[3..6] {
        if (0.0..MIN_LENGTH).contains(v) {
            *v = MIN_LENGTH;
        }
    }
    Obb::from_params(&p).map_err(|e| Error::parse(path, format!("{place}.box"), e.to_string()))
}

/// How a file's hierarchy was obtained.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Origin {
    /// Rebuilt exactly from our own keys.
    Scores,
    /// Built from StructureNet's tree node by node.
    Tree,
    /// The tree gave no valid hierarchy; built by our builder over all leaves.
    Builder,
}

/// Reads a StructureNet hierarchy file's text (`path` names it in errors and gives the id of
/// files without our keys).
pub fn from_structurenet(text: &str, path: &Path) -> Result<Shape> {
    from_structurenet_with_origin(text, path).map(|(s, _)| s)
}

/// [`from_structurenet`], also saying how the hierarchy was obtained.
pub fn from_structurenet_with_origin(text: &str, path: &Path) -> Result<(Shape, Origin)> {
    let (nodes, meta) = parse_tree(text, path)?;
    match meta {
        Some(m) => Ok((from_scores(&nodes, m, path)?, Origin::Scores)),
        None => from_tree(&nodes, path),
    }
}

fn from_scores(nodes: &[InNode], meta: Value, path: &Path) -> Result<Shape> {
    let meta: ShapeMeta =
        serde_json::from_value(meta).map_err(|e| Error::parse(path, "root.scores_shape", e.to_string()))?;
    if meta.format != FORMAT || meta.version != VERSION {
        return Err(Error::parse(
            path,
            "root.scores_shape",
            format!("{} v{} is not {FORMAT} v{VERSION}", meta.format, meta.version),
        ));
    }
    if meta.parts == 0 || meta.parts > MAX_PARTS || meta.nodes > nodes.len() {
        return Err(Error::parse(
            path,
            "root.scores_shape",
            format!(
                "{} parts and {} hierarchy nodes do not fit a file of {} nodes (at most \
                 {MAX_PARTS} parts)",
                meta.parts,
                meta.nodes,
                nodes.len()
            ),
        ));
    }
    let metas: Vec<Option<NodeMeta>> = nodes
        .iter()
        .map(|n| {
            n.meta
                .clone()
                .map(|m| {
                    serde_json::from_value(m)
                        .map_err(|e| Error::parse(path, format!("{}.scores", n.place), e.to_string()))
                })
                .transpose()
        })
        .collect::<Result<_>>()?;
    let mut parts: Vec<Option<Part>> = vec![None; meta.parts];
    let mut hnodes: Vec<Option<Node>> = vec![None; meta.nodes];
    let node_of = |c: usize| metas[c].as_ref().and_then(|m| m.node);
    for (n, m) in nodes.iter().zip(&metas) {
        let Some(m) = m else { continue };
        let bad = |msg: String| Error::parse(path, format!("{}.scores", n.place), msg);
        if let (Some(p), false) = (m.part, m.implied) {
            let slot = parts
                .get_mut(p)
                .ok_or_else(|| bad(format!("part {p} is out of range ({} parts)", meta.parts)))?;
            if slot.is_some() {
                return Err(bad(format!("part {p} appears twice")));
            }
            let obb = n.obb.ok_or_else(|| bad("a part's node has no box".into()))?;
            *slot = Some(Part {
                obb: read_box(&obb, path, &n.place)?,
                label: m.label.clone(),
                mesh: m.mesh.clone(),
                provenance: m.provenance.clone(),
            });
        }
        let Some(id) = m.node else { continue };
        let kid = |k: usize| -> Result<NodeId> {
            n.children
                .get(k)
                .and_then(|&c| node_of(c))
                .ok_or_else(|| bad(format!("child {k} is not a node of the hierarchy")))
        };
        let node = match m.kind {
            Some(NodeType::Leaf) => Node::Leaf {
                part: m.part.ok_or_else(|| bad("a leaf has no part".into()))?,
            },
            Some(NodeType::Adj) => Node::Adj {
                left: kid(0)?,
                right: kid(1)?,
            },
            Some(NodeType::Sym) => Node::Sym {
                child: kid(0)?,
                symmetry: m
                    .symmetry
                    .ok_or_else(|| bad("a symmetry node has no symmetry".into()))?
                    .validated()
                    .map_err(|e| bad(e.to_string()))?,
                copies: m.copies.clone(),
            },
            None => return Err(bad("node has no kind".into())),
        };
        let slot = hnodes
            .get_mut(id)
            .ok_or_else(|| bad(format!("node {id} is out of range ({} nodes)", meta.nodes)))?;
        if slot.is_some() {
            return Err(bad(format!("node {id} appears twice")));
        }
        *slot = Some(node);
    }
    let parts: Vec<Part> = parts
        .into_iter()
        .enumerate()
        .map(|(i, p)| p.ok_or_else(|| Error::parse(path, "root", format!("part {i} is missing"))))
        .collect::<Result<_>>()?;
    let hierarchy = match meta.root {
        None => None,
        Some(root) => Some(Hierarchy {
            root,
            nodes: hnodes
                .into_iter()
                .enumerate()
                .map(|(i, n)| {
                    n.ok_or_else(|| Error::parse(path, "root", format!("hierarchy node {i} is missing")))
                })
                .collect::<Result<_>>()?,
        }),
    };
    let mut shape = Shape::new(meta.id, parts, hierarchy);
    shape.category = meta.category;
    shape.validate().map_err(|e| e.in_file(path))?;
    Ok(shape)
}

/// A built subtree: its node in the output arena, its parts and a box around it.
struct Unit {
    node: NodeId,
    parts: Vec<usize>,
    obb: Obb,
}

fn aabb_box(boxes: impl IntoIterator<Item = Obb>) -> Obb {
    let mut lo = Vec3::repeat(f64::INFINITY);
    let mut hi = Vec3::repeat(f64::NEG_INFINITY);
    for b in boxes {
        let (l, h) = b.aabb();
        lo = lo.inf(&l);
        hi = hi.sup(&h);
    }
    Obb::axis_aligned((lo + hi) * 0.5, (hi - lo).sup(&Vec3::repeat(MIN_LENGTH)))
}

fn find(uf: &mut [usize], mut x: usize) -> usize {
    while uf[x] != x {
        uf[x] = uf[uf[x]];
        x = uf[x];
    }
    x
}

fn from_tree(nodes: &[InNode], path: &Path) -> Result<(Shape, Origin)> {
    let mut full: Vec<String> = vec![String::new(); nodes.len()];
    let mut part_of: Vec<Option<usize>> = vec![None; nodes.len()];
    let mut parts: Vec<Part> = Vec::new();
    for i in 0..nodes.len() {
        let n = &nodes[i];
        for &c in &n.children {
            full[c] = if i == 0 {
                nodes[c].label.clone()
            } else {
                format!("{}/{}", full[i], nodes[c].label)
            };
        }
        if n.children.is_empty() {
            if parts.len() >= MAX_PARTS {
                return Err(Error::parse(
                    path,
                    &n.place,
                    format!("more than {MAX_PARTS} parts"),
                ));
            }
            let obb = n
                .obb
                .ok_or_else(|| Error::parse(path, &n.place, "a leaf has no box"))?;
            let label = if i == 0 { n.label.clone() } else { full[i].clone() };
            part_of[i] = Some(parts.len());
            parts.push(Part {
                obb: read_box(&obb, path, &n.place)?,
                label: Some(label).filter(|l| !l.is_empty()),
                mesh: None,
                provenance: None,
            });
        }
    }
    let id = safe_id(path.file_stem().and_then(|s| s.to_str()).unwrap_or("shape"));
    let boxes: Vec<Obb> = parts.iter().map(|p| p.obb).collect();
    let opts = BuildOptions::default();
    let (h, origin) = match tree_hierarchy(nodes, &part_of, &boxes, &opts) {
        Ok(h) if h.validate(parts.len()).is_ok() => (h, Origin::Tree),
        _ => (try_build_hierarchy(&boxes, &opts)?, Origin::Builder),
    };
    let mut shape = Shape::new(id, parts, Some(h));
    shape.category = Some(nodes[0].label.trim().to_string()).filter(|c| !c.is_empty());
    shape.validate().map_err(|e| e.in_file(path))?;
    Ok((shape, origin))
}

/// Our hierarchy from StructureNet's tree, node by node bottom-up (see the module docs).
fn tree_hierarchy(
    nodes: &[InNode],
    part_of: &[Option<usize>],
    boxes: &[Obb],
    opts: &BuildOptions,
) -> Result<Hierarchy> {
    let mut h = Hierarchy {
        root: 0,
        nodes: Vec::new(),
    };
    let mut units: Vec<Option<Unit>> = (0..nodes.len()).map(|_| None).collect();
    for i in (0..nodes.len()).rev() {
        let n = &nodes[i];
        if let Some(p) = part_of[i] {
            let node = h.push(Node::Leaf { part: p });
            units[i] = Some(Unit {
                node,
                parts: vec![p],
                obb: boxes[p],
            });
            continue;
        }
        let mut kids: Vec<Option<Unit>> = n.children.iter().map(|&c| units[c].take()).collect();
        if kids.iter().any(Option::is_none) {
            return Err(Error::invalid("structurenet tree", "a child was not built"));
        }
        // Children linked by sym edges, when each is a single part.
        let single = |k: &Option<Unit>| k.as_ref().is_some_and(|u| u.parts.len() == 1);
        let mut uf: Vec<usize> = (0..kids.len()).collect();
        for &(a, b, t) in &n.edges {
            if t != EdgeType::Adj && single(&kids[a]) && single(&kids[b]) {
                let (ra, rb) = (find(&mut uf, a), find(&mut uf, b));
                uf[ra.max(rb)] = ra.min(rb);
            }
        }
        let mut comps: BTreeMap<usize, Vec<usize>> = BTreeMap::new();
        for k in 0..kids.len() {
            let r = find(&mut uf, k);
            comps.entry(r).or_default().push(k);
        }
        let mut list: Vec<Unit> = Vec::new();
        for (_, members) in comps {
            let member_parts: Vec<usize> = members
                .iter()
                .map(|&k| kids[k].as_ref().map_or(0, |u| u.parts[0]))
                .collect();
            let group = if members.len() > 1 {
                let bx: Vec<Obb> = member_parts.iter().map(|&p| boxes[p]).collect();
                let gs = detect_symmetry_groups(&bx, opts);
                gs.into_iter()
                    .next()
                    .filter(|g| g.copies.len() + 1 == members.len())
            } else {
                None
            };
            match group {
                Some(g) => {
                    let gen_unit = kids[members[g.generator]].take();
                    let Some(gen_unit) = gen_unit else { continue };
                    let copies: Vec<usize> = g.copies.iter().map(|&c| member_parts[c]).collect();
                    let node = h.push(Node::Sym {
                        child: gen_unit.node,
                        symmetry: g.symmetry,
                        copies,
                    });
                    let mut ps = vec![member_parts[g.generator]];
                    ps.extend(g.copies.iter().map(|&c| member_parts[c]));
                    list.push(Unit {
                        node,
                        obb: aabb_box(ps.iter().map(|&p| boxes[p])),
                        parts: ps,
                    });
                    for &k in &members {
                        kids[k] = None;
                    }
                }
                None => list.extend(members.iter().filter_map(|&k| kids[k].take())),
            }
        }
        let own_box = n.obb.and_then(|p| Obb::from_params(&p).ok());
        let unit = if list.len() == 1 {
            list.pop()
        } else {
            Some(join_units(&mut h, list, opts)?)
        };
        let mut unit = unit.ok_or_else(|| Error::invalid("structurenet tree", "a node has no children"))?;
        if let Some(b) = own_box {
            unit.obb = b;
        }
        units[i] = Some(unit);
    }
    let root = units[0]
        .take()
        .ok_or_else(|| Error::invalid("structurenet tree", "the root was not built"))?;
    h.root = root.node;
    Ok(h.compacted())
}

/// Joins units by our builder over one box per unit: its symmetry groups stay when they relate
/// single parts; otherwise their units are joined by adjacency.
fn join_units(h: &mut Hierarchy, units: Vec<Unit>, opts: &BuildOptions) -> Result<Unit> {
    let bx: Vec<Obb> = units.iter().map(|u| u.obb).collect();
    let b = try_build_hierarchy(&bx, opts)?;
    let mut placed = vec![0; b.nodes.len()];
    for id in b.post_order() {
        placed[id] = match &b.nodes[id] {
            Node::Leaf { part } => units[*part].node,
            Node::Adj { left, right } => h.push(Node::Adj {
                left: placed[*left],
                right: placed[*right],
            }),
            Node::Sym {
                child,
                symmetry,
                copies,
            } => {
                if b.all_parts(id).iter().all(|&u| units[u].parts.len() == 1) && !copies.is_empty() {
                    h.push(Node::Sym {
                        child: placed[*child],
                        symmetry: *symmetry,
                        copies: copies.iter().map(|&u| units[u].parts[0]).collect(),
                    })
                } else {
                    let mut node = placed[*child];
                    for &c in copies {
                        node = h.push(Node::Adj {
                            left: node,
                            right: units[c].node,
                        });
                    }
                    node
                }
            }
        };
    }
    let parts: Vec<usize> = units.iter().flat_map(|u| u.parts.iter().copied()).collect();
    Ok(Unit {
        node: placed[b.root],
        obb: aabb_box(units.iter().map(|u| u.obb)),
        parts,
    })
}

/// Reads a StructureNet hierarchy file.
pub fn load_structurenet(path: impl AsRef<Path>) -> Result<Shape> {
    let path = path.as_ref();
    from_structurenet(&read_text(path)?, path)
}

/// Writes a shape as a StructureNet hierarchy file.
pub fn save_structurenet(shape: &Shape, path: impl AsRef<Path>) -> Result<()> {
    crate::error::write_file(path, to_structurenet_string(shape)?.as_bytes())
}

/// StructureNet's split lists in a folder (`train.txt`, `test.txt`, `val.txt`: one id a line):
/// train -> train, test and val -> test (held out). Returns the map and the files read.
fn read_splits(dir: &Path) -> Result<(HashMap<String, Split>, Vec<String>)> {
    let mut map = HashMap::new();
    let mut found = Vec::new();
    for (name, split) in [
        ("train.txt", Split::Train),
        ("val.txt", Split::Test),
        ("test.txt", Split::Test),
    ] {
        let f = dir.join(name);
        if !f.is_file() {
            continue;
        }
        found.push(name.to_string());
        for line in read_text(&f)?.lines() {
            let id = line.trim();
            if !id.is_empty() {
                map.entry(id.to_string()).or_insert(split);
            }
        }
    }
    Ok((map, found))
}

/// Imports StructureNet hierarchy files (`input`: one `.json` file or a folder of them, such
/// as `chair_hier/`) into a dataset folder `out`. Shape ids are the file stems (our own files
/// keep their id). The split comes from `train.txt`/`val.txt`/`test.txt` in the folder when
/// present (val counts as test), else from a hash of the id. Files that cannot be read are
/// listed in the index's `skipped`.
pub fn import(input: &Path, out: &Path, opts: &ImportOptions) -> Result<ImportReport> {
    let meta = std::fs::metadata(input).map_err(|e| Error::io(input, e))?;
    let (files, dir) = if meta.is_file() {
        let dir = input.parent().map(Path::to_path_buf).unwrap_or_default();
        (vec![input.to_path_buf()], dir)
    } else {
        let mut files: Vec<PathBuf> = std::fs::read_dir(input)
            .map_err(|e| Error::io(input, e))?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.is_file() && p.extension().is_some_and(|x| x.eq_ignore_ascii_case("json")))
            .collect();
        files.sort();
        (files, input.to_path_buf())
    };
    if files.is_empty() {
        return Err(Error::invalid(
            input.display().to_string(),
            "the folder holds no .json files",
        ));
    }
    let (official, split_files) = read_splits(&dir)?;
    let results: Vec<Result<(Shape, Origin)>> = files
        .par_iter()
        .map(|f| from_structurenet_with_origin(&read_text(f)?, f))
        .collect();
    let rule = if split_files.is_empty() {
        format!(
            "hash of the shape id (seed {}), test fraction {}",
            opts.seed, opts.test_fraction
        )
    } else {
        format!(
            "the official lists ({}: train -> train, val and test -> test); shapes in none: hash \
             of the id (seed {}, test fraction {})",
            split_files.join(", "),
            opts.seed,
            opts.test_fraction
        )
    };
    let mut w = DatasetWriter::create(
        out,
        "structurenet",
        &input.display().to_string(),
        &rule,
        opts.overwrite,
    )?;
    let mut seen = HashSet::new();
    let mut skipped: Vec<(String, String)> = Vec::new();
    let mut origins: BTreeMap<&str, usize> = BTreeMap::new();
    let (mut unlisted, mut meshes_dropped, mut parts) = (0usize, 0usize, 0usize);
    for (file, r) in files.iter().zip(results) {
        let name = file.display().to_string();
        let (mut shape, origin) = match r {
            Ok(x) => x,
            Err(e) => {
                skipped.push((name, e.to_string()));
                continue;
            }
        };
        if let Some(want) = &opts.category {
            match &shape.category {
                Some(c) if !c.eq_ignore_ascii_case(want) => {
                    skipped.push((name, format!("category {c:?} is not {want:?}")));
                    continue;
                }
                Some(_) => {}
                None => shape.category = Some(want.clone()),
            }
        }
        if !seen.insert(shape.id.clone()) {
            skipped.push((
                name,
                format!("shape id {:?} is used by an earlier file", shape.id),
            ));
            continue;
        }
        // Part meshes of our own files come along when they lie beside the input file.
        let src_dir = file.parent().map(Path::to_path_buf).unwrap_or_default();
        for p in &mut shape.parts {
            if let Some(m) = p.mesh.clone() {
                let src = src_dir.join(&m);
                if src.is_file() {
                    let bytes = crate::error::read_file(&src)?;
                    crate::error::write_file(w.dir().join("shapes").join(&m), &bytes)?;
                } else {
                    p.mesh = None;
                    meshes_dropped += 1;
                }
            }
        }
        let stem = file.file_stem().and_then(|s| s.to_str()).unwrap_or_default();
        let split = match official.get(stem).or_else(|| official.get(&shape.id)) {
            Some(s) => *s,
            None => {
                unlisted += 1;
                split_for(shape.id.as_bytes(), opts.seed, opts.test_fraction)
            }
        };
        w.add(&shape, split)?;
        parts += shape.parts.len();
        let o = match origin {
            Origin::Scores => "rebuilt from our keys",
            Origin::Tree => "built from the tree",
            Origin::Builder => "built by the builder over all leaves",
        };
        *origins.entry(o).or_default() += 1;
    }
    if seen.is_empty() {
        let why: Vec<String> = skipped.iter().take(3).map(|(_, r)| r.clone()).collect();
        return Err(Error::invalid(
            input.display().to_string(),
            format!("no shape could be imported: {}", why.join("; ")),
        ));
    }
    for (s, r) in &skipped {
        w.skip(s.clone(), r.clone());
    }
    let mut notes = vec![format!(
        "{} StructureNet files: {} shapes with {parts} parts imported, {} skipped",
        files.len(),
        files.len() - skipped.len(),
        skipped.len()
    )];
    notes.push(format!(
        "hierarchies: {}",
        origins
            .iter()
            .map(|(k, v)| format!("{v} {k}"))
            .collect::<Vec<_>>()
            .join(", ")
    ));
    if !split_files.is_empty() && unlisted > 0 {
        notes.push(format!("{unlisted} shapes are in no split list (hash split)"));
    }
    if meshes_dropped > 0 {
        notes.push(format!(
            "{meshes_dropped} part mesh references dropped: the files are not beside the input"
        ));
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

    fn leg(x: f64, z: f64) -> Part {
        let mut p = Part::from_obb(Obb::axis_aligned(
            Vec3::new(x, -0.3, z),
            Vec3::new(0.05, 0.4, 0.06),
        ));
        p.label = Some("leg".into());
        p
    }

    fn refl(n: Vec3) -> Symmetry {
        Symmetry::Reflect {
            normal: n,
            point: Vec3::zeros(),
        }
    }

    /// Seat 0 beside legs: sym_z(sym_x(leg 1, [2]), [3, 4]), and an implied rotation over a
    /// knob (part 5), so explicit, nested and implied copies are all there.
    fn sample() -> Shape {
        let seat = Part::from_obb(Obb::axis_aligned(Vec3::zeros(), Vec3::new(1.0, 0.1, 1.0)));
        let mut knob = Part::from_obb(Obb::axis_aligned(
            Vec3::new(0.3, 0.1, 0.0),
            Vec3::new(0.05, 0.05, 0.05),
        ));
        knob.mesh = Some("s/knob.obj".into());
        knob.provenance = Some(Provenance {
            shape: "other".into(),
            part: 3,
        });
        let parts = vec![
            seat,
            leg(0.4, 0.3),
            leg(-0.4, 0.3),
            leg(0.4, -0.3),
            leg(-0.4, -0.3),
            knob,
        ];
        let h = Hierarchy {
            root: 7,
            nodes: vec![
                Node::Leaf { part: 1 },
                Node::Sym {
                    child: 0,
                    symmetry: refl(Vec3::x()),
                    copies: vec![2],
                },
                Node::Sym {
                    child: 1,
                    symmetry: refl(Vec3::z()),
                    copies: vec![3, 4],
                },
                Node::Leaf { part: 0 },
                Node::Adj { left: 3, right: 2 },
                Node::Leaf { part: 5 },
                Node::Sym {
                    child: 5,
                    symmetry: Symmetry::Rotate {
                        axis: Vec3::y(),
                        point: Vec3::zeros(),
                        count: 3,
                    },
                    copies: vec![],
                },
                Node::Adj { left: 4, right: 6 },
            ],
        };
        let mut s = Shape::new("sample", parts, Some(h));
        s.category = Some("chair".into());
        s.validate().unwrap();
        s
    }

    /// Every node has id, label and a 12-number box; edges name valid children.
    fn check_structurenet_shape(v: &Value) -> (usize, usize) {
        let (mut nodes, mut leaves) = (0, 0);
        let mut stack = vec![v];
        while let Some(n) = stack.pop() {
            nodes += 1;
            assert!(n["id"].is_u64() && n["label"].is_string());
            let b = n["box"].as_array().unwrap();
            assert_eq!(b.len(), 12);
            assert!(b.iter().all(Value::is_f64));
            match n.get("children") {
                None => {
                    leaves += 1;
                    assert!(n.get("edges").is_none());
                }
                Some(c) => {
                    let c = c.as_array().unwrap();
                    assert!(!c.is_empty());
                    for e in n.get("edges").and_then(Value::as_array).into_iter().flatten() {
                        assert!((e["part_a"].as_u64().unwrap() as usize) < c.len());
                        assert!((e["part_b"].as_u64().unwrap() as usize) < c.len());
                    }
                    stack.extend(c.iter());
                }
            }
        }
        (nodes, leaves)
    }

    #[test]
    fn round_trip_is_exact_and_copies_are_real_leaves() {
        let s = sample();
        let v = to_structurenet(&s).unwrap();
        let (_, leaves) = check_structurenet_shape(&v);
        // 5 real parts + seat... 6 parts, plus 2 implied knob copies.
        assert_eq!(leaves, 8);
        assert_eq!(v["label"], "chair");
        let text = serde_json::to_string(&v).unwrap();
        let back = from_structurenet(&text, Path::new("x.json")).unwrap();
        assert_eq!(back, s);
        // The rotation node: knob, then two implied copies turned by 120 and 240 degrees.
        let rot = &v["children"][1];
        assert_eq!(rot["children"].as_array().unwrap().len(), 3);
        let e = rot["edges"].as_array().unwrap();
        assert_eq!(e.len(), 2);
        assert_eq!(e[1]["type"], "ROT_SYM");
        assert!((e[1]["params"][6].as_f64().unwrap() - std::f64::consts::TAU * 2.0 / 3.0).abs() < 1e-12);
        let copy = &rot["children"][1];
        assert_eq!(copy["scores"]["implied"], true);
        let c = &copy["box"];
        // (0.3, 0.1, 0) turned by 120 degrees about y.
        let a = std::f64::consts::TAU / 3.0;
        assert!((c[0].as_f64().unwrap() - 0.3 * a.cos()).abs() < 1e-12);
        assert!((c[2].as_f64().unwrap() + 0.3 * a.sin()).abs() < 1e-12);
        // The leg group: generator sub-pair, then the mirrored pair (legs 3 and 4).
        let legs = &v["children"][0]["children"][1];
        assert_eq!(legs["label"], "leg");
        let pair = &legs["children"][1];
        assert_eq!(pair["scores"]["instance"], 1);
        assert_eq!(pair["children"][0]["scores"]["part"], 3);
        assert_eq!(pair["children"][1]["scores"]["part"], 4);
        assert_eq!(legs["edges"][0]["type"], "REF_SYM");
        // Internal boxes bound their subtree: all four legs span x in [-0.425, 0.425].
        let lb = &legs["box"];
        assert!((lb[3].as_f64().unwrap() - 0.85).abs() < 1e-12);
    }

    #[test]
    fn flat_and_single_part_shapes_round_trip() {
        let mut s = sample();
        s.hierarchy = None;
        let back = from_structurenet(&to_structurenet_string(&s).unwrap(), Path::new("f.json")).unwrap();
        assert_eq!(back, s);
        let one = Shape::new("one", vec![leg(0.0, 0.0)], Some(Hierarchy::leaf(0)));
        let v = to_structurenet(&one).unwrap();
        assert_eq!(v["label"], "shape");
        assert_eq!(v["children"][0]["label"], "leg");
        let back = from_structurenet(&v.to_string(), Path::new("o.json")).unwrap();
        assert_eq!(back, one);
    }

    fn node(label: &str, c: [f64; 3], l: [f64; 3]) -> Value {
        json!({"id": 0, "label": label, "box": [c[0], c[1], c[2], l[0], l[1], l[2], 1.0, 0.0, 0.0, 0.0, 1.0, 0.0]})
    }

    /// A StructureNet chair: back, seat, and a leg base of four legs linked by sym edges.
    fn foreign() -> Value {
        let legs: Vec<Value> = [(0.4, 0.3), (-0.4, 0.3), (0.4, -0.3), (-0.4, -0.3)]
            .iter()
            .map(|&(x, z)| node("leg", [x, -0.3, z], [0.05, 0.4, 0.06]))
            .collect();
        let mut base = node("regular_leg_base", [0.0, -0.3, 0.0], [0.85, 0.4, 0.66]);
        base["children"] = Value::Array(legs);
        base["edges"] = json!([
            {"part_a": 0, "part_b": 1, "type": "REF_SYM", "params": [0.0, -0.3, 0.3, 1.0, 0.0, 0.0]},
            {"part_a": 0, "part_b": 2, "type": "REF_SYM", "params": []},
            {"part_a": 0, "part_b": 3, "type": "ROT_SYM", "params": []},
        ]);
        let mut chair_base = node("chair_base", [0.0, -0.3, 0.0], [0.85, 0.4, 0.66]);
        chair_base["children"] = json!([base]);
        let mut root = node("chair", [0.0, 0.2, 0.0], [1.0, 1.4, 1.0]);
        root["children"] = json!([
            node("chair_back", [0.0, 0.5, -0.45], [1.0, 0.9, 0.1]),
            node("chair_seat", [0.0, 0.0, 0.0], [1.0, 0.1, 1.0]),
            chair_base,
        ]);
        root["edges"] = json!([
            {"part_a": 0, "part_b": 1, "type": "ADJ"},
            {"part_a": 1, "part_b": 2, "type": "ADJ"},
        ]);
        root
    }

    #[test]
    fn reads_structurenet_files_without_our_keys() {
        let text = foreign().to_string();
        let (s, origin) = from_structurenet_with_origin(&text, Path::new("/d/178.json")).unwrap();
        assert_eq!(origin, Origin::Tree);
        assert_eq!(s.id, "178");
        assert_eq!(s.category.as_deref(), Some("chair"));
        assert_eq!(s.parts.len(), 6);
        assert_eq!(s.parts[0].label.as_deref(), Some("chair_back"));
        assert_eq!(
            s.parts[2].label.as_deref(),
            Some("chair_base/regular_leg_base/leg")
        );
        assert!((s.parts[5].obb.center - Vec3::new(-0.4, -0.3, -0.3)).norm() < 1e-12);
        let h = s.hierarchy.as_ref().unwrap();
        h.validate(6).unwrap();
        // The four legs form one subtree, apart from back and seat, with their mirror symmetry.
        let legs: Vec<usize> = (0..h.nodes.len())
            .filter(|&id| {
                let mut p = h.all_parts(id);
                p.sort();
                p == vec![2, 3, 4, 5]
            })
            .collect();
        assert_eq!(legs.len(), 1);
        let (_, _, sym) = h.type_counts();
        assert!(sym >= 1, "the legs' symmetry is kept");
        // Placed boxes: no implied copies (every leg is a part).
        assert_eq!(s.placed_boxes().len(), 6);
    }

    #[test]
    fn sym_edges_over_a_rotation_make_one_group() {
        // Five spokes on a ring, linked by ROT_SYM edges: one group of 5.
        let spokes: Vec<Value> = (0..5)
            .map(|k| {
                let a = std::f64::consts::TAU * k as f64 / 5.0;
                let (c, s) = (a.cos(), a.sin());
                json!({"id": k, "label": "spoke", "box": [0.5 * c, 0.0, -0.5 * s, 0.3, 0.05, 0.05, c, 0.0, -s, 0.0, 1.0, 0.0]})
            })
            .collect();
        let edges: Vec<Value> = (1..5)
            .map(|k| json!({"part_a": 0, "part_b": k, "type": "ROT_SYM", "params": []}))
            .collect();
        let root = json!({"id": 0, "label": "wheel", "children": spokes, "edges": edges});
        let s = from_structurenet(&root.to_string(), Path::new("w.json")).unwrap();
        let h = s.hierarchy.as_ref().unwrap();
        let Node::Sym { symmetry, copies, .. } = &h.nodes[h.root] else {
            panic!("root is {:?}", h.nodes[h.root]);
        };
        assert_eq!(symmetry.count(), 5);
        assert_eq!(copies.len(), 4);
        assert!(matches!(symmetry, Symmetry::Rotate { .. }));
    }

    #[test]
    fn bad_files_name_the_place() {
        let p = Path::new("bad.json");
        let mut v = foreign();
        v["children"][1]["box"] = json!([1, 2, 3]);
        let e = from_structurenet(&v.to_string(), p).unwrap_err().to_string();
        assert!(e.contains("bad.json") && e.contains("root.children[1]"), "{e}");
        let mut v = foreign();
        v["edges"][0]["part_b"] = json!(7);
        let e = from_structurenet(&v.to_string(), p).unwrap_err().to_string();
        assert!(e.contains("part_b must be a child index below 3"), "{e}");
        let mut v = foreign();
        v["children"][0].as_object_mut().unwrap().remove("box");
        let e = from_structurenet(&v.to_string(), p).unwrap_err().to_string();
        assert!(e.contains("a leaf has no box"), "{e}");
        assert!(from_structurenet("{\"label\": 3}", p).is_err());
        assert!(from_structurenet("[", p).is_err());
        // Our keys tampered with: a part twice.
        let mut v = to_structurenet(&sample()).unwrap();
        v["children"][0]["children"][0]["scores"]["part"] = json!(1);
        assert!(from_structurenet(&v.to_string(), p).is_err());
        // Nesting beyond serde_json's limit is an error, not a crash.
        let deep = "{\"label\":\"a\",\"children\":[".repeat(200)
            + "{\"label\":\"b\",\"box\":[0,0,0,1,1,1,1,0,0,0,1,0]}"
            + &"]}".repeat(200);
        assert!(from_structurenet(&deep, p).is_err());
    }

    #[test]
    fn import_uses_the_official_split_lists() {
        let tmp = tempfile::tempdir().unwrap();
        let dir = tmp.path().join("chair_hier");
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join("178.json"), foreign().to_string()).unwrap();
        std::fs::write(dir.join("179.json"), to_structurenet_string(&sample()).unwrap()).unwrap();
        std::fs::write(dir.join("180.json"), "{}").unwrap();
        std::fs::write(dir.join("test.txt"), "178\n").unwrap();
        std::fs::write(dir.join("train.txt"), "179\n").unwrap();
        let out = tmp.path().join("ds");
        let r = import(&dir, &out, &ImportOptions::default()).unwrap();
        let idx = &r.index;
        assert_eq!(idx.shapes.len(), 2);
        assert_eq!(idx.skipped.len(), 1);
        let e178 = idx.shapes.iter().find(|e| e.id == "178").unwrap();
        assert_eq!(e178.split, Split::Test);
        let e = idx.shapes.iter().find(|e| e.id == "sample").unwrap();
        assert_eq!(e.split, Split::Train);
        let back = crate::io::load_shape(out.join(&e.file)).unwrap();
        let mut want = sample();
        want.parts[5].mesh = None; // the mesh file was not beside the input
        assert_eq!(back, want);
        assert!(r.notes.iter().any(|n| n.contains("mesh")));
    }
}
