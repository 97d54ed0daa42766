//! Part retrieval: boxes that composition synthesised have no geometry of their own, so they
//! are filled with the nearest real part of a shape database, fitted to the box (paper,
//! "Synthesizing fine-grained shape geometry": database parts retrieved by context codes, after
//! Li et al. 2017).
//!
//! A part is described by its box relative to its shape (position, size, aspect, orientation),
//! its label when it has one and, optionally, a context code from the model (the decoded outer
//! code of its leaf, which summarises the structure around it, or its inner code). The database
//! holds the descriptors of every part with a mesh; a query is a brute-force weighted k-nearest
//! search, which for the few thousand parts of a dataset takes microseconds.

use super::SourceGeometry;
use crate::error::{Error, Result};
use crate::geom::{Mesh, Obb, Vec3};
use crate::io::dataset::DatasetIndex;
use crate::io::export::load_part_mesh;
use crate::io::obj::write_obj;
use crate::model::{Model, TreeRef};
use crate::structure::{Hierarchy, Node, Shape};
use serde::Serialize;
use std::collections::HashMap;
use std::path::{Path, PathBuf};

/// Length of the geometric part of a descriptor: position (3), sorted sizes (3), aspect (2),
/// directions of the longest and the shortest box axis (3 + 3, unsigned).
pub const GEOMETRY_DIM: usize = 14;

/// Which code of the model describes a part's context.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum ContextCode {
    /// Geometry (and label) only.
    None,
    /// The inner (bottom-up) code of the part's leaf: its box as the encoder sees it.
    Inner,
    /// The outer (top-down) code of the part's leaf: the structure around it.
    #[default]
    Outer,
}

/// Weights of the descriptor terms in the retrieval distance (squared differences).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct DescriptorWeights {
    /// Box center relative to the shape's bounds center, in shape diagonals.
    pub position: f64,
    /// Box lengths sorted longest first, in shape diagonals.
    pub size: f64,
    /// The two shorter lengths over the longest one.
    pub aspect: f64,
    /// |direction| of the longest and of the shortest axis: a leg is not a stretcher.
    pub orientation: f64,
    /// Added once when both parts have labels and they differ.
    pub label: f64,
    /// Squared distance of unit-length codes (0..4).
    pub code: f64,
}

impl Default for DescriptorWeights {
    fn default() -> Self {
        DescriptorWeights {
            position: 1.0,
            size: 4.0,
            aspect: 1.0,
            orientation: 0.5,
            label: 0.5,
            code: 0.25,
        }
    }
}

/// What describes one part for retrieval.
#[derive(Debug, Clone, PartialEq)]
pub struct PartDescriptor {
    /// Box numbers relative to the shape's bounds, laid out as [`GEOMETRY_DIM`] says.
    pub geometry: [f64; GEOMETRY_DIM],
    /// Part label; the label term counts only when both parts have one.
    pub label: Option<String>,
    /// Unit-length context code.
    pub code: Option<Vec<f32>>,
}

impl PartDescriptor {
    /// The descriptor of box `obb` in a shape with bounds `(lo, hi)`.
    pub fn of_box(obb: &Obb, bounds: (Vec3, Vec3)) -> PartDescriptor {
        let (lo, hi) = bounds;
        let diag = (hi - lo).norm().max(1e-12);
        let pos = (obb.center - (lo + hi) * 0.5) / diag;
        let mut order = [0usize, 1, 2];
        order.sort_by(|&a, &b| obb.lengths[b].total_cmp(&obb.lengths[a]));
        let l = order.map(|k| obb.lengths[k]);
        let long = obb.axes[order[0]].abs();
        let short = obb.axes[order[2]].abs();
        let longest = l[0].max(1e-12);
        PartDescriptor {
            geometry: [
                pos.x,
                pos.y,
                pos.z,
                l[0] / diag,
                l[1] / diag,
                l[2] / diag,
                l[1] / longest,
                l[2] / longest,
                long.x,
                long.y,
                long.z,
                short.x,
                short.y,
                short.z,
            ],
            label: None,
            code: None,
        }
    }

    /// Weighted squared distance; the label and code terms count only when both sides have one.
    pub fn distance2(&self, other: &PartDescriptor, w: &DescriptorWeights) -> f64 {
        let g = |r: std::ops::Range<usize>| -> f64 {
            r.map(|i| (self.geometry[i] - other.geometry[i]).powi(2)).sum()
        };
        let mut d = w.position * g(0..3) + w.size * g(3..6) + w.aspect * g(6..8) + w.orientation * g(8..14);
        if let (Some(a), Some(b)) = (&self.label, &other.label) {
            if a != b {
                d += w.label;
            }
        }
        if let (Some(a), Some(b)) = (&self.code, &other.code) {
            if a.len() == b.len() {
                d += w.code
                    * a.iter()
                        .zip(b)
                        .map(|(x, y)| ((x - y) as f64).powi(2))
                        .sum::<f64>();
            }
        }
        d
    }
}

/// Descriptors of every part of a shape; `codes[i]` is part i's context code when known.
pub fn describe_shape(shape: &Shape, codes: Option<&[Option<Vec<f32>>]>) -> Vec<PartDescriptor> {
    let bounds = shape.bounds();
    shape
        .parts
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let mut d = PartDescriptor::of_box(&p.obb, bounds);
            d.label = p.label.clone();
            d.code = codes.and_then(|c| c.get(i).cloned().flatten());
            d
        })
        .collect()
}

/// Which leaf stands for every part: the part's own leaf, or for an explicit symmetry copy the
/// leaf of its generator (a copy shares its generator's context).
fn leaf_of_parts(h: &Hierarchy, num_parts: usize) -> Vec<Option<usize>> {
    let mut leaf = vec![None; num_parts];
    let order = h.post_order();
    for &id in &order {
        if let Node::Leaf { part } = h.nodes[id] {
            if part < num_parts {
                leaf[part] = Some(id);
            }
        }
    }
    // Copies of copies resolve top-down: repeat until nothing changes (depth is small).
    for _ in 0..8 {
        let mut changed = false;
        for &id in &order {
            for (_, gen, copy) in h.sym_instances(id) {
                if copy < num_parts && leaf[copy].is_none() {
                    if let Some(l) = leaf.get(gen).copied().flatten() {
                        leaf[copy] = Some(l);
                        changed = true;
                    }
                }
            }
        }
        if !changed {
            break;
        }
    }
    leaf
}

/// A shape scaled uniformly about the origin (boxes and symmetry groups).
fn scaled(shape: &Shape, s: f64) -> Shape {
    let mut out = shape.clone();
    for p in &mut out.parts {
        p.obb.center *= s;
        p.obb.lengths *= s;
    }
    if let Some(h) = &mut out.hierarchy {
        let lin = nalgebra::Matrix3::identity() * s;
        for node in &mut h.nodes {
            if let Node::Sym { symmetry, .. } = node {
                *symmetry = symmetry.transformed(&lin, &Vec3::zeros());
            }
        }
    }
    out
}

/// Unit-length context codes of every part of every shape (`None` for shapes without a
/// hierarchy, for parts without a leaf, or everywhere when `kind` is [`ContextCode::None`]).
/// Shapes are scaled to `diagonal` first when given, so codes of shapes in other units compare.
/// One batched pass; a shape the model cannot lay out gets no codes instead of failing all.
pub fn context_codes(
    model: &Model,
    shapes: &[&Shape],
    kind: ContextCode,
    diagonal: Option<f64>,
) -> Vec<Vec<Option<Vec<f32>>>> {
    let none = |s: &Shape| vec![None; s.parts.len()];
    if kind == ContextCode::None {
        return shapes.iter().map(|s| none(s)).collect();
    }
    let prepared: Vec<Shape> = shapes
        .iter()
        .map(|s| match diagonal {
            Some(d) if d > 0.0 && s.diagonal() > 1e-12 => scaled(s, d / s.diagonal()),
            _ => (*s).clone(),
        })
        .collect();
    let boxes: Vec<Vec<Obb>> = prepared.iter().map(Shape::boxes).collect();
    let run = |idx: &[usize]| -> Result<Vec<Vec<Option<Vec<f32>>>>> {
        let forest: Vec<TreeRef> = idx
            .iter()
            .map(|&i| TreeRef {
                boxes: &boxes[i],
                hierarchy: prepared[i].hierarchy.as_ref().expect("filtered"),
            })
            .collect();
        match kind {
            ContextCode::Inner => model.encode(&forest),
            _ => model.decode_outer(&forest, true),
        }
    };
    let with_h: Vec<usize> = (0..shapes.len())
        .filter(|&i| prepared[i].hierarchy.is_some())
        .collect();
    let mut per_node: Vec<Option<Vec<Option<Vec<f32>>>>> = vec![None; shapes.len()];
    match run(&with_h) {
        Ok(all) => {
            for (&i, codes) in with_h.iter().zip(all) {
                per_node[i] = Some(codes);
            }
        }
        Err(_) => {
            for &i in &with_h {
                if let Ok(mut c) = run(&[i]) {
                    per_node[i] = c.pop();
                }
            }
        }
    }
    shapes
        .iter()
        .zip(&per_node)
        .map(|(s, nodes)| {
            let (Some(h), Some(nodes)) = (&s.hierarchy, nodes) else {
                return none(s);
            };
            leaf_of_parts(h, s.parts.len())
                .into_iter()
                .map(|leaf| {
                    let c = nodes.get(leaf?)?.as_ref()?;
                    let n = c.iter().map(|x| x * x).sum::<f32>().sqrt();
                    (n > 0.0 && n.is_finite()).then(|| c.iter().map(|x| x / n).collect())
                })
                .collect()
        })
        .collect()
}

/// One database part.
#[derive(Debug, Clone)]
pub struct DbPart {
    /// Id of the shape it belongs to.
    pub shape: String,
    /// Its index in that shape.
    pub part: usize,
    /// Category of its shape, when known.
    pub category: Option<String>,
    /// Its box, in its shape's coordinates.
    pub obb: Obb,
    /// Its mesh file.
    pub mesh: PathBuf,
    /// Its descriptor, relative to its own shape's bounds.
    pub descriptor: PartDescriptor,
}

/// How a database is built.
#[derive(Debug, Clone, Copy, Default)]
pub struct DatabaseOptions {
    /// Which model code joins the descriptors (only when the database is built with a model).
    pub code: ContextCode,
    /// Diagonal shapes are scaled to before their codes are computed (the query shape's).
    pub code_diagonal: Option<f64>,
}

/// Every part with a mesh of a set of shapes, described for retrieval. Built once; meshes are
/// read only when a part is retrieved.
#[derive(Debug, Clone)]
pub struct PartDatabase {
    /// Where the parts come from (a dataset folder or "sources").
    pub source: String,
    /// Shapes the parts were taken from, with or without meshes.
    pub shapes: usize,
    /// Parts whose mesh file exists, in shape and part order.
    pub parts: Vec<DbPart>,
    /// Parts that were left out because they have no mesh file.
    pub without_mesh: usize,
}

impl PartDatabase {
    /// The parts of every shape of a dataset folder (`index.json` + shape files).
    pub fn load(dir: impl AsRef<Path>, model: Option<&Model>, opts: &DatabaseOptions) -> Result<Self> {
        let dir = dir.as_ref();
        if !dir.is_dir() {
            return Err(Error::invalid(
                dir.display().to_string(),
                "the parts database is not a folder (give a dataset folder with index.json)",
            ));
        }
        let index = DatasetIndex::load(dir)?;
        let shapes = index.load_shapes(dir, None)?;
        let folders: Vec<Option<PathBuf>> = index
            .entries(None)
            .map(|e| dir.join(&e.file).parent().map(Path::to_path_buf))
            .collect();
        let geometry: Vec<SourceGeometry> = shapes
            .iter()
            .zip(&folders)
            .map(|(shape, f)| SourceGeometry {
                shape,
                folder: f.as_deref(),
                rotation: nalgebra::Matrix3::identity(),
            })
            .collect();
        Self::from_shapes(&geometry, dir.display().to_string(), model, opts)
    }

    /// The parts of the given shapes (e.g. the composition's sources).
    pub fn from_shapes(
        shapes: &[SourceGeometry],
        source: impl Into<String>,
        model: Option<&Model>,
        opts: &DatabaseOptions,
    ) -> Result<Self> {
        let refs: Vec<&Shape> = shapes.iter().map(|s| s.shape).collect();
        let codes = match model {
            Some(m) => context_codes(m, &refs, opts.code, opts.code_diagonal),
            None => refs.iter().map(|s| vec![None; s.parts.len()]).collect(),
        };
        let mut db = PartDatabase {
            source: source.into(),
            shapes: shapes.len(),
            parts: Vec::new(),
            without_mesh: 0,
        };
        for (src, codes) in shapes.iter().zip(&codes) {
            let descs = describe_shape(src.shape, Some(codes));
            for (i, (part, d)) in src.shape.parts.iter().zip(descs).enumerate() {
                let mesh = part.mesh.as_ref().map(|m| match src.folder {
                    Some(f) => f.join(m),
                    None => PathBuf::from(m),
                });
                match mesh {
                    Some(mesh) if mesh.is_file() => db.parts.push(DbPart {
                        shape: src.shape.id.clone(),
                        part: i,
                        category: src.shape.category.clone(),
                        obb: part.obb,
                        mesh,
                        descriptor: d,
                    }),
                    _ => db.without_mesh += 1,
                }
            }
        }
        Ok(db)
    }

    /// Number of parts with a mesh: those a query can return.
    pub fn len(&self) -> usize {
        self.parts.len()
    }

    /// Whether no part has a mesh (every query then returns nothing).
    pub fn is_empty(&self) -> bool {
        self.parts.is_empty()
    }

    /// The `k` nearest parts as `(index into parts, distance)`, nearest first. With a category,
    /// only parts of shapes of that category count, unless the database has none.
    pub fn query(
        &self,
        q: &PartDescriptor,
        category: Option<&str>,
        k: usize,
        w: &DescriptorWeights,
    ) -> Vec<(usize, f64)> {
        let in_cat = |p: &DbPart| category.is_none_or(|c| p.category.as_deref() == Some(c));
        let any_in_cat = self.parts.iter().any(in_cat);
        let mut d: Vec<(usize, f64)> = self
            .parts
            .iter()
            .enumerate()
            .filter(|(_, p)| !any_in_cat || in_cat(p))
            .map(|(i, p)| (i, q.distance2(&p.descriptor, w)))
            .collect();
        let k = k.min(d.len());
        if k == 0 {
            return Vec::new();
        }
        if k < d.len() {
            d.select_nth_unstable_by(k - 1, |a, b| a.1.total_cmp(&b.1));
            d.truncate(k);
        }
        d.sort_by(|a, b| a.1.total_cmp(&b.1).then(a.0.cmp(&b.0)));
        d.into_iter().map(|(i, v)| (i, v.max(0.0).sqrt())).collect()
    }
}

/// One synthesised part filled from the database.
#[derive(Debug, Clone, Serialize)]
pub struct RetrievedPart {
    /// Index of the part in the composed shape.
    pub index: usize,
    /// Database shape and part the mesh comes from.
    pub db_shape: String,
    /// Index of that part in its database shape.
    pub db_part: usize,
    /// Descriptor distance (0 = same box shape, place and context).
    pub distance: f64,
    /// Explicit symmetry copy that took its generator's pick, so the group looks alike.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub copy_of: Option<usize>,
    /// The written mesh file, relative to the output folder (`meshes/part_<i>.obj`).
    pub mesh: String,
}

/// A synthesised part that stays a box, and why.
#[derive(Debug, Clone, Serialize)]
pub struct UnfilledPart {
    /// Index of the part in the composed shape.
    pub index: usize,
    /// Why it stays a box, in words.
    pub reason: String,
}

/// What retrieval did.
#[derive(Debug, Clone, Default, Serialize)]
pub struct RetrievalReport {
    /// Where the database parts come from (a dataset folder or "sources").
    pub database: String,
    /// Shapes in the database.
    pub database_shapes: usize,
    /// Parts with a mesh in the database.
    pub database_parts: usize,
    /// Whether context codes took part in the distances (both query and database had them).
    pub codes_used: bool,
    /// Synthesised parts filled with a database mesh, by index.
    pub retrieved: Vec<RetrievedPart>,
    /// Synthesised parts left as boxes, by index.
    pub boxes_only: Vec<UnfilledPart>,
    /// Seconds to build the database (set by whoever built it).
    pub seconds_database: f64,
    /// Seconds to retrieve and fit the meshes (building the database not included).
    pub seconds: f64,
}

/// How synthesised parts are filled.
#[derive(Debug, Clone, Default)]
pub struct RetrievalOptions {
    /// Weights of the descriptor distance.
    pub weights: DescriptorWeights,
    /// Take parts of any category (else only parts of shapes of the composed shape's category,
    /// when the database has any).
    pub any_category: bool,
}

/// Fills every part without provenance and without a mesh (a synthesised box) with the mesh of
/// its nearest database part, mapped from that part's box onto it (axes relabelled as in
/// [`super::transfer_meshes`]), written to `out_dir/meshes/part_<i>.obj`. `codes[i]` is the
/// composed part i's context code (see [`context_codes`]). Explicit symmetry copies of a filled
/// generator take the generator's pick.
pub fn retrieve_meshes(
    composed: &mut Shape,
    db: &PartDatabase,
    codes: Option<&[Option<Vec<f32>>]>,
    opts: &RetrievalOptions,
    out_dir: &Path,
) -> Result<RetrievalReport> {
    let start = std::time::Instant::now();
    let mut report = RetrievalReport {
        database: db.source.clone(),
        database_shapes: db.shapes,
        database_parts: db.len(),
        ..Default::default()
    };
    report.codes_used = codes.is_some_and(|c| c.iter().any(Option::is_some))
        && db.parts.iter().any(|p| p.descriptor.code.is_some());
    let targets: Vec<usize> = (0..composed.parts.len())
        .filter(|&i| composed.parts[i].provenance.is_none() && composed.parts[i].mesh.is_none())
        .collect();
    if targets.is_empty() {
        return Ok(report);
    }
    // Generator of every explicit copy, resolved to the first generator.
    let mut generator: HashMap<usize, usize> = HashMap::new();
    if let Some(h) = &composed.hierarchy {
        for id in h.post_order() {
            for (_, gen, copy) in h.sym_instances(id) {
                generator.insert(copy, gen);
            }
        }
    }
    let root_of = |mut i: usize| {
        for _ in 0..16 {
            match generator.get(&i) {
                Some(&g) if g != i => i = g,
                _ => break,
            }
        }
        i
    };
    let descs = describe_shape(composed, codes);
    let category = (!opts.any_category)
        .then_some(composed.category.as_deref())
        .flatten();
    let mut picks: HashMap<usize, (usize, f64)> = HashMap::new();
    let mut cache: HashMap<usize, Mesh> = HashMap::new();
    // Generators first, so copies can share their pick.
    let mut order = targets.clone();
    order.sort_by_key(|&i| (root_of(i) != i, i));
    for i in order {
        let root = root_of(i);
        let shared = (root != i).then(|| picks.get(&root).copied()).flatten();
        let (pick, distance, copy_of) = match shared {
            Some((p, d)) => (p, d, Some(root)),
            None => match db.query(&descs[i], category, 1, &opts.weights).first() {
                Some(&(p, d)) => (p, d, None),
                None => {
                    report.boxes_only.push(UnfilledPart {
                        index: i,
                        reason: format!("no part of the database ({}) has a mesh", db.source),
                    });
                    continue;
                }
            },
        };
        picks.insert(i, (pick, distance));
        let dbp = &db.parts[pick];
        if let std::collections::hash_map::Entry::Vacant(e) = cache.entry(pick) {
            e.insert(load_part_mesh(&dbp.mesh)?);
        }
        let mesh = &cache[&pick];
        let part = &mut composed.parts[i];
        let target = part.obb.relabeled_like(&dbp.obb);
        let moved = mesh.transformed(&dbp.obb.affine_to(&target));
        let name = format!("meshes/part_{i}.obj");
        write_obj(out_dir.join(&name), &moved)?;
        part.mesh = Some(name.clone());
        report.retrieved.push(RetrievedPart {
            index: i,
            db_shape: dbp.shape.clone(),
            db_part: dbp.part,
            distance,
            copy_of,
            mesh: name,
        });
    }
    report.retrieved.sort_by_key(|r| r.index);
    report.boxes_only.sort_by_key(|r| r.index);
    report.seconds = start.elapsed().as_secs_f64();
    Ok(report)
}
