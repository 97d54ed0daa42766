//! Princeton Segmentation Benchmark importer: `off/N.off` meshes with human segmentations
//! `seg/N/N_K.seg` become shapes whose parts are the segments' connected pieces.
//!
//! Per model:
//! 1. segmentation `K = opts.segmentation` (default 0); a model without `N_K.seg` uses its
//!    lowest-numbered one, and the report notes it;
//! 2. coincident vertices are welded (within [`WELD_TOLERANCE_REL`] of the bounds diagonal),
//!    so duplicated vertices do not split a piece;
//! 3. each segment's faces are split into connected components (faces sharing a vertex);
//! 4. tiny components are not parts of their own: a component is tiny when it has fewer than
//!    [`MIN_COMPONENT_TRIANGLES`] triangles, or when its area is both under
//!    [`TINY_AREA_FRACTION`] of the model's area and under [`TINY_RELATIVE`] of the segment's
//!    largest component. Each tiny component joins the nearest non-tiny component of the same
//!    segment (distance between axis-aligned bounds; the segment's largest component is never
//!    tiny). Similar-sized pieces (four legs labelled as one segment) stay separate parts;
//! 5. every part gets its mesh (`shapes/<id>/part_K.obj`), a tight box, label `seg<S>` and
//!    provenance (model id, segment id); the hierarchy comes from the builder.
//!
//! Categories follow the model number: 61-80 airplane, 101-120 chair, 141-160 table; other
//! numbers get none. Models that cannot be imported are listed in `index.skipped`.

use super::dataset::{split_for, DatasetWriter};
use super::obj::{prepare_shape, sub_mesh, write_prepared, PartMesh, PreparedShape};
use super::off::read_off;
use super::seg::read_seg;
use super::{ImportOptions, ImportReport};
use crate::error::{Error, Result};
use crate::geom::{Mesh, Vec3};
use crate::structure::Provenance;
use rayon::prelude::*;
use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};

/// Vertices closer than this share of the bounds diagonal (in every coordinate) are welded.
pub const WELD_TOLERANCE_REL: f64 = 1e-7;
/// Components with fewer triangles are always tiny.
pub const MIN_COMPONENT_TRIANGLES: usize = 8;
/// Components under this share of the model's surface area (and under [`TINY_RELATIVE`] of
/// their segment's largest component) are tiny.
pub const TINY_AREA_FRACTION: f64 = 0.005;
/// See [`TINY_AREA_FRACTION`].
pub const TINY_RELATIVE: f64 = 0.1;

/// The category of a PSB model number (only the ranges of the shipped categories).
pub fn category_of(model: u32) -> Option<&'static str> {
    match model {
        61..=80 => Some("airplane"),
        101..=120 => Some("chair"),
        141..=160 => Some("table"),
        _ => None,
    }
}

const CATEGORIES: [&str; 3] = ["airplane", "chair", "table"];

/// What happened to one model besides its parts.
struct ModelInfo {
    segmentation: usize,
    fallback: bool,
    merged: usize,
}

type ModelResult = Result<(PreparedShape, ModelInfo)>;

/// Imports a PSB folder (with `off/` and `seg/`) into a dataset folder `out`.
pub fn import(input: &Path, out: &Path, opts: &ImportOptions) -> Result<ImportReport> {
    let off_dir = input.join("off");
    let mut skipped: Vec<(String, String)> = Vec::new();
    let mut models: Vec<(u32, PathBuf)> = Vec::new();
    for entry in std::fs::read_dir(&off_dir).map_err(|e| Error::io(&off_dir, e))? {
        let path = entry.map_err(|e| Error::io(&off_dir, e))?.path();
        if !path.extension().is_some_and(|x| x.eq_ignore_ascii_case("off")) {
            continue;
        }
        match path
            .file_stem()
            .and_then(|s| s.to_str())
            .and_then(|s| s.parse().ok())
        {
            Some(n) => models.push((n, path)),
            None => skipped.push((
                path.display().to_string(),
                "file name is not a PSB model number".into(),
            )),
        }
    }
    models.sort();
    if let Some(c) = &opts.category {
        models.retain(|(n, _)| category_of(*n) == Some(c.as_str()));
        if models.is_empty() {
            let known = if CATEGORIES.contains(&c.as_str()) {
                String::new()
            } else {
                format!(" (categories: {})", CATEGORIES.join(", "))
            };
            return Err(Error::invalid(
                input.display().to_string(),
                format!("no models of category {c:?}{known}"),
            ));
        }
    }
    if models.is_empty() {
        return Err(Error::invalid(
            off_dir.display().to_string(),
            "no N.off meshes found",
        ));
    }
    let wanted = opts.segmentation.unwrap_or(0);
    let results: Vec<(u32, PathBuf, ModelResult)> = models
        .par_iter()
        .map(|(n, path)| (*n, path.clone(), import_model(input, *n, path, wanted)))
        .collect();

    let mut ok = Vec::new();
    let mut notes = Vec::new();
    let mut fallbacks = Vec::new();
    let mut merged = 0;
    for (n, path, r) in results {
        match r {
            Ok((p, info)) => {
                if info.fallback {
                    fallbacks.push(format!("{n} (used {})", info.segmentation));
                }
                merged += info.merged;
                ok.push(p);
            }
            Err(e) => skipped.push((path.display().to_string(), e.to_string())),
        }
    }
    if ok.is_empty() {
        let why: Vec<&str> = skipped.iter().take(3).map(|(_, r)| r.as_str()).collect();
        return Err(Error::invalid(
            input.display().to_string(),
            format!("no model could be imported: {}", why.join("; ")),
        ));
    }
    let rule = format!(
        "hash of the model id (seed {}), test fraction {}",
        opts.seed, opts.test_fraction
    );
    let mut w = DatasetWriter::create(out, "psb", &input.display().to_string(), &rule, opts.overwrite)?;
    let mut per_category: BTreeMap<String, (usize, usize)> = BTreeMap::new();
    for p in &ok {
        let split = split_for(p.shape.id.as_bytes(), opts.seed, opts.test_fraction);
        write_prepared(&mut w, p, split)?;
        let c = per_category
            .entry(p.shape.category.clone().unwrap_or_else(|| "-".into()))
            .or_default();
        c.0 += 1;
        c.1 += p.shape.parts.len();
    }
    for (source, reason) in &skipped {
        w.skip(source.clone(), reason.clone());
    }
    notes.push(format!("segmentation {wanted} requested"));
    if !fallbacks.is_empty() {
        notes.push(format!(
            "models without segmentation {wanted}, lowest available used: {}",
            fallbacks.join(", ")
        ));
    }
    for (c, (shapes, parts)) in &per_category {
        notes.push(format!(
            "{c}: {shapes} models, {parts} parts ({:.1} per model)",
            *parts as f64 / *shapes as f64
        ));
    }
    notes.push(format!("{merged} tiny components merged into larger ones"));
    notes.extend(skipped.iter().map(|(s, r)| format!("skipped {s}: {r}")));
    Ok(ImportReport {
        index: w.finish()?,
        notes,
    })
}

/// Reads model `n` and turns it into a shape.
fn import_model(input: &Path, n: u32, off: &Path, wanted: usize) -> Result<(PreparedShape, ModelInfo)> {
    let m = read_off(off)?;
    if m.mesh.triangles.is_empty() {
        return Err(Error::invalid(off.display().to_string(), "the mesh has no faces"));
    }
    let (seg_path, k) = pick_segmentation(&input.join("seg").join(n.to_string()), n, wanted)?;
    let face_seg = read_seg(&seg_path, m.faces)?;
    let tri_seg: Vec<u32> = m.triangle_face.iter().map(|&f| face_seg[f as usize]).collect();
    let (parts, merged) = segment_parts(&m.mesh, &tri_seg);
    let id = n.to_string();
    let parts = parts
        .into_iter()
        .map(|(s, mesh)| PartMesh {
            label: Some(format!("seg{s}")),
            mesh,
            provenance: Some(Provenance {
                shape: id.clone(),
                part: s as usize,
            }),
        })
        .collect();
    let shape = prepare_shape(&id, category_of(n).map(String::from), parts).map_err(|e| e.in_file(off))?;
    Ok((
        shape,
        ModelInfo {
            segmentation: k,
            fallback: k != wanted,
            merged,
        },
    ))
}

/// `N_K.seg` for the wanted `K`, else the lowest `K` in the folder.
fn pick_segmentation(dir: &Path, n: u32, wanted: usize) -> Result<(PathBuf, usize)> {
    let exact = dir.join(format!("{n}_{wanted}.seg"));
    if exact.is_file() {
        return Ok((exact, wanted));
    }
    let prefix = format!("{n}_");
    let lowest = std::fs::read_dir(dir)
        .map_err(|e| Error::io(dir, e))?
        .filter_map(|e| e.ok())
        .filter_map(|e| {
            let name = e.file_name().into_string().ok()?;
            let k: usize = name.strip_prefix(&prefix)?.strip_suffix(".seg")?.parse().ok()?;
            Some((k, e.path()))
        })
        .min();
    lowest.map(|(k, p)| (p, k)).ok_or_else(|| {
        Error::invalid(
            dir.display().to_string(),
            format!("no {n}_K.seg segmentation files"),
        )
    })
}

/// A connected piece of one segment.
struct Component {
    segment: u32,
    triangles: Vec<u32>,
    area: f64,
    lo: Vec3,
    hi: Vec3,
}

/// Splits the mesh into parts: per segment, connected components of the welded mesh with tiny
/// ones merged (see the module docs). Returns (segment id, part mesh) ordered by segment, then
/// by first triangle, and how many components were merged.
fn segment_parts(mesh: &Mesh, tri_seg: &[u32]) -> (Vec<(u32, Mesh)>, usize) {
    let diag = mesh.bounds().map(|(lo, hi)| (hi - lo).norm()).unwrap_or(0.0);
    let (positions, remap) = weld(&mesh.positions, WELD_TOLERANCE_REL * diag);
    let tris: Vec<[u32; 3]> = mesh
        .triangles
        .iter()
        .map(|t| t.map(|v| remap[v as usize]))
        .collect();

    // Triangles of one segment that share a welded vertex are connected.
    let mut uf = UnionFind::new(tris.len());
    let mut first_at: HashMap<(u32, u32), u32> = HashMap::with_capacity(tris.len() * 2);
    for (t, tri) in tris.iter().enumerate() {
        for &v in tri {
            let first = *first_at.entry((v, tri_seg[t])).or_insert(t as u32);
            uf.union(first as usize, t);
        }
    }
    let mut comp_of_root: HashMap<usize, usize> = HashMap::new();
    let mut comps: Vec<Component> = Vec::new();
    for (t, tri) in tris.iter().enumerate() {
        let root = uf.find(t);
        let c = *comp_of_root.entry(root).or_insert_with(|| {
            comps.push(Component {
                segment: tri_seg[t],
                triangles: Vec::new(),
                area: 0.0,
                lo: Vec3::repeat(f64::INFINITY),
                hi: Vec3::repeat(f64::NEG_INFINITY),
            });
            comps.len() - 1
        });
        let [a, b, d] = tri.map(|v| positions[v as usize]);
        let comp = &mut comps[c];
        comp.triangles.push(t as u32);
        comp.area += (b - a).cross(&(d - a)).norm() * 0.5;
        for p in [a, b, d] {
            comp.lo = comp.lo.inf(&p);
            comp.hi = comp.hi.sup(&p);
        }
    }
    let merged = merge_tiny(&mut comps);
    comps.sort_by_key(|c| (c.segment, c.triangles[0]));
    let parts = comps
        .into_iter()
        .map(|c| {
            let t: Vec<[u32; 3]> = c.triangles.iter().map(|&t| tris[t as usize]).collect();
            (c.segment, sub_mesh(&positions, &t))
        })
        .collect();
    (parts, merged)
}

/// Moves the triangles of tiny components into the nearest non-tiny component of the same
/// segment and drops them; returns how many were merged. Components stay in first-triangle
/// order.
fn merge_tiny(comps: &mut Vec<Component>) -> usize {
    let total: f64 = comps.iter().map(|c| c.area).sum();
    let mut largest: HashMap<u32, (f64, usize)> = HashMap::new();
    for (i, c) in comps.iter().enumerate() {
        let e = largest.entry(c.segment).or_insert((c.area, i));
        if c.area > e.0 {
            *e = (c.area, i);
        }
    }
    let tiny: Vec<bool> = comps
        .iter()
        .enumerate()
        .map(|(i, c)| {
            let (big, big_i) = largest[&c.segment];
            i != big_i
                && (c.triangles.len() < MIN_COMPONENT_TRIANGLES
                    || (c.area < TINY_AREA_FRACTION * total && c.area < TINY_RELATIVE * big))
        })
        .collect();
    let gap = |a: &Component, b: &Component| {
        let d = (b.lo - a.hi).sup(&(a.lo - b.hi)).sup(&Vec3::zeros());
        d.norm()
    };
    let mut target = vec![None; comps.len()];
    for i in (0..comps.len()).filter(|&i| tiny[i]) {
        target[i] = (0..comps.len())
            .filter(|&j| !tiny[j] && comps[j].segment == comps[i].segment)
            .min_by(|&a, &b| {
                gap(&comps[i], &comps[a])
                    .total_cmp(&gap(&comps[i], &comps[b]))
                    .then(comps[b].area.total_cmp(&comps[a].area))
                    .then(a.cmp(&b))
            });
    }
    let mut merged = 0;
    for i in 0..comps.len() {
        if let Some(j) = target[i] {
            let moved = std::mem::take(&mut comps[i].triangles);
            comps[j].triangles.extend(moved);
            merged += 1;
        }
    }
    comps.retain(|c| !c.triangles.is_empty());
    for c in comps.iter_mut() {
        c.triangles.sort_unstable();
    }
    merged
}

/// Welds vertices within `tol` of each other (in every coordinate; greedy in vertex order):
/// the kept positions and, for each input vertex, its kept index.
fn weld(positions: &[Vec3], tol: f64) -> (Vec<Vec3>, Vec<u32>) {
    let mut kept: Vec<Vec3> = Vec::with_capacity(positions.len());
    let mut remap = Vec::with_capacity(positions.len());
    if tol <= 0.0 {
        let mut exact: HashMap<[u64; 3], u32> = HashMap::with_capacity(positions.len());
        for p in positions {
            let key = [p.x, p.y, p.z].map(|c| (c + 0.0).to_bits());
            let id = *exact.entry(key).or_insert_with(|| {
                kept.push(*p);
                (kept.len() - 1) as u32
            });
            remap.push(id);
        }
        return (kept, remap);
    }
    let cell = |p: &Vec3| [p.x, p.y, p.z].map(|c| (c / tol).floor() as i64);
    let mut grid: HashMap<[i64; 3], Vec<u32>> = HashMap::with_capacity(positions.len());
    for p in positions {
        let c = cell(p);
        let mut found = None;
        'search: for dx in -1..=1 {
            for dy in -1..=1 {
                for dz in -1..=1 {
                    let key = [
                        c[0].saturating_add(dx),
                        c[1].saturating_add(dy),
                        c[2].saturating_add(dz),
                    ];
                    if let Some(ids) = grid.get(&key) {
                        if let Some(&id) = ids.iter().find(|&&id| (kept[id as usize] - p).amax() <= tol) {
                            found = Some(id);
                            break 'search;
                        }
                    }
                }
            }
        }
        let id = found.unwrap_or_else(|| {
            kept.push(*p);
            let id = (kept.len() - 1) as u32;
            grid.entry(c).or_default().push(id);
            id
        });
        remap.push(id);
    }
    (kept, remap)
}

/// Disjoint sets with path halving and union by size.
struct UnionFind {
    parent: Vec<usize>,
    size: Vec<u32>,
}

impl UnionFind {
    fn new(n: usize) -> Self {
        UnionFind {
            parent: (0..n).collect(),
            size: vec![1; n],
        }
    }

    fn find(&mut self, mut x: usize) -> usize {
        while self.parent[x] != x {
            self.parent[x] = self.parent[self.parent[x]];
            x = self.parent[x];
        }
        x
    }

    fn union(&mut self, a: usize, b: usize) {
        let (mut a, mut b) = (self.find(a), self.find(b));
        if a == b {
            return;
        }
        if self.size[a] < self.size[b] {
            std::mem::swap(&mut a, &mut b);
        }
        self.parent[b] = a;
        self.size[a] += self.size[b];
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A closed axis-aligned box mesh (12 triangles) with its own 8 vertices.
    fn box_mesh(lo: [f64; 3], hi: [f64; 3]) -> Mesh {
        let positions = (0..8)
            .map(|i| Vec3::from_fn(|k, _| if i >> k & 1 == 1 { hi[k] } else { lo[k] }))
            .collect();
        let quads = [
            [0, 1, 3, 2],
            [4, 6, 7, 5],
            [0, 4, 5, 1],
            [2, 3, 7, 6],
            [0, 2, 6, 4],
            [1, 5, 7, 3],
        ];
        let triangles = quads
            .iter()
            .flat_map(|q| [[q[0], q[1], q[2]], [q[0], q[2], q[3]]])
            .collect();
        Mesh { positions, triangles }
    }

    #[test]
    fn welding_joins_duplicates_and_components_split_segments() {
        // Two boxes in segment 0 (far apart), one box in segment 1 touching the first. Every box
        // has duplicated vertices: each triangle gets its own copies.
        let mut m = Mesh::default();
        for b in [
            box_mesh([0.0; 3], [1.0; 3]),
            box_mesh([5.0, 0.0, 0.0], [6.0, 1.0, 1.0]),
            box_mesh([0.0, 1.0, 0.0], [1.0, 2.0, 1.0]),
        ] {
            let soup = Mesh {
                positions: b
                    .triangles
                    .iter()
                    .flat_map(|t| t.map(|v| b.positions[v as usize]))
                    .collect(),
                triangles: (0..12u32).map(|t| [3 * t, 3 * t + 1, 3 * t + 2]).collect(),
            };
            m.append(&soup);
        }
        let seg: Vec<u32> = (0..36).map(|t| if t < 24 { 0 } else { 1 }).collect();
        let (parts, merged) = segment_parts(&m, &seg);
        assert_eq!(merged, 0);
        let summary: Vec<(u32, usize, usize)> = parts
            .iter()
            .map(|(s, m)| (*s, m.triangles.len(), m.positions.len()))
            .collect();
        // Welded: 8 vertices per box; the touching box is another segment, so not joined.
        assert_eq!(summary, vec![(0, 12, 8), (0, 12, 8), (1, 12, 8)]);
        assert!((parts[1].1.bounds().unwrap().0 - Vec3::new(5.0, 0.0, 0.0)).norm() < 1e-12);
    }

    #[test]
    fn tiny_components_join_the_nearest_piece_of_their_segment() {
        // Segment 0: two big boxes and a sliver triangle pair near the second one.
        let mut m = box_mesh([0.0; 3], [1.0; 3]);
        m.append(&box_mesh([3.0, 0.0, 0.0], [4.0, 1.0, 1.0]));
        let base = m.positions.len() as u32;
        m.positions.extend([
            Vec3::new(4.1, 0.0, 0.0),
            Vec3::new(4.2, 0.0, 0.0),
            Vec3::new(4.2, 0.1, 0.0),
            Vec3::new(4.1, 0.1, 0.0),
        ]);
        m.triangles.push([base, base + 1, base + 2]);
        m.triangles.push([base, base + 2, base + 3]);
        let seg = vec![0; m.triangles.len()];
        let (parts, merged) = segment_parts(&m, &seg);
        assert_eq!(merged, 1);
        assert_eq!(parts.len(), 2);
        assert_eq!(parts[0].1.triangles.len(), 12);
        assert_eq!(parts[1].1.triangles.len(), 14);
        // A segment made only of a small piece still becomes a part.
        let mut seg = seg;
        *seg.last_mut().unwrap() = 1;
        let n = seg.len();
        seg[n - 2] = 1;
        let (parts, merged) = segment_parts(&m, &seg);
        assert_eq!(merged, 0);
        assert_eq!(parts.iter().map(|p| p.0).collect::<Vec<_>>(), vec![0, 0, 1]);
    }

    #[test]
    fn categories_follow_model_numbers() {
        assert_eq!(category_of(61), Some("airplane"));
        assert_eq!(category_of(120), Some("chair"));
        assert_eq!(category_of(141), Some("table"));
        assert_eq!(category_of(100), None);
    }
}
