//! Docking: parts mapped box by box may miss each other by a little where they connect (a mesh
//! rarely fills its box to the corners). A small least-squares problem over per-part
//! translations and per-axis scales closes the gaps between the closest "docking points" of
//! adjacent parts (paper, "Synthesizing fine-grained shape geometry", after Kalogerakis et al.
//! 2012), while a regulariser keeps every part near its place and symmetric copies move
//! alike. Linearised and re-solved a few times, as the closest points move with the parts.

use super::SourceGeometry;
use crate::error::Result;
use crate::geom::contact::{
    closest_points as box_closest, from_glam, overlap_volume, to_glam, to_parry, ContactGraph,
};
use crate::geom::{Mesh, Obb, Vec3};
use crate::io::export::load_part_mesh;
use crate::io::obj::write_obj;
use crate::structure::Shape;
use nalgebra::{DMatrix, DVector, Matrix3};
use parry3d_f64::math::Pose;
use parry3d_f64::query::{self, ClosestPoints};
use parry3d_f64::shape::{Cuboid, TriMesh};
use serde::Serialize;
use std::collections::HashMap;
use std::path::Path;

/// Settings of the docking fit. Lengths are shares of the shape diagonal.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct DockingOptions {
    /// Parts whose boxes are at most this far apart are adjacent...
    pub contact_tol: f64,
    /// ... when their geometry is at most this far apart (meshes stop short of their boxes).
    pub geometry_tol: f64,
    /// Also fit a scale per box axis (else translations only).
    pub scales: bool,
    /// Weight of ||translation||^2 (per unit diagonal) against the squared gaps.
    pub translation_weight: f64,
    /// Weight of ||diagonal * scale change||^2.
    pub scale_weight: f64,
    /// Factor on both weights for synthesised parts (no provenance): they move more freely.
    pub synthesized_factor: f64,
    /// Weight of the symmetry rows: a copy's motion is its generator's mapped by the group.
    pub symmetry_weight: f64,
    /// Largest scale change per axis.
    pub max_scale: f64,
    /// Re-linearisations (closest points are recomputed every time).
    pub iterations: usize,
}

impl Default for DockingOptions {
    fn default() -> Self {
        DockingOptions {
            contact_tol: 0.02,
            geometry_tol: 0.04,
            scales: true,
            translation_weight: 0.01,
            scale_weight: 0.05,
            synthesized_factor: 0.25,
            symmetry_weight: 100.0,
            max_scale: 0.2,
            iterations: 4,
        }
    }
}

/// One adjacent pair and its gap (in % of the shape diagonal) before and after docking.
#[derive(Debug, Clone, Serialize)]
pub struct DockedPair {
    /// Index of the first part in the shape (the smaller index).
    pub a: usize,
    /// Index of the second part.
    pub b: usize,
    /// Gap between their geometry before docking (0 when touching).
    pub gap_before_pct: f64,
    /// Gap between their geometry after docking.
    pub gap_after_pct: f64,
}

/// What docking did. Gaps are distances between the parts' geometry (meshes where present,
/// else boxes) in % of the shape diagonal, over all adjacent pairs (touching ones count 0).
#[derive(Debug, Clone, Default, Serialize)]
pub struct DockingReport {
    /// Every adjacent pair that was docked; none means nothing moved and every number is 0.
    pub pairs: Vec<DockedPair>,
    /// Largest gap before docking.
    pub gap_before_max_pct: f64,
    /// Mean gap before docking.
    pub gap_before_mean_pct: f64,
    /// Largest gap after docking.
    pub gap_after_max_pct: f64,
    /// Mean gap after docking.
    pub gap_after_mean_pct: f64,
    /// Largest translation of a part, % of the diagonal.
    pub max_translation_pct: f64,
    /// Largest scale change of a box axis, %.
    pub max_scale_pct: f64,
    /// Parts moved or scaled by more than 0.01% of the diagonal.
    pub moved_parts: usize,
    /// Wall time of the fit in seconds (reading and writing mesh files not included).
    pub seconds: f64,
}

/// A part's geometry for closest-point queries.
enum Geo {
    Mesh(Box<TriMesh>),
    Box(Pose, Cuboid),
}

impl Geo {
    fn new(obb: &Obb, mesh: Option<&Mesh>) -> Geo {
        if let Some(m) = mesh.filter(|m| !m.triangles.is_empty()) {
            let verts = m.positions.iter().map(to_glam).collect();
            if let Ok(t) = TriMesh::new(verts, m.triangles.clone()) {
                return Geo::Mesh(Box::new(t));
            }
        }
        let (p, c) = to_parry(obb);
        Geo::Box(p, c)
    }

    fn pose_shape(&self) -> (Pose, &dyn parry3d_f64::shape::Shape) {
        match self {
            Geo::Mesh(t) => (Pose::IDENTITY, t.as_ref()),
            Geo::Box(p, c) => (*p, c),
        }
    }
}

/// Closest points of two parts within `margin`: `Some((p, q, d))` with `d = 0` and a common
/// point when they intersect, `None` when farther apart.
fn closest(a: &Geo, b: &Geo, boxes: (&Obb, &Obb), margin: f64) -> Option<(Vec3, Vec3, f64)> {
    let (pa, sa) = a.pose_shape();
    let (pb, sb) = b.pose_shape();
    let common = || {
        let c = box_closest(boxes.0, boxes.1);
        let m = (c.on_a + c.on_b) * 0.5;
        Some((m, m, 0.0))
    };
    // A part sunk into another (most of the smaller box inside the larger) touches it, even
    // where their surfaces are apart.
    let small = boxes.0.volume().min(boxes.1.volume());
    if small > 0.0 && overlap_volume(boxes.0, boxes.1) > 0.5 * small {
        return common();
    }
    match query::closest_points(&pa, sa, &pb, sb, margin) {
        Ok(ClosestPoints::WithinMargin(p, q)) => {
            let (p, q) = (from_glam(p), from_glam(q));
            Some((p, q, (p - q).norm()))
        }
        Ok(ClosestPoints::Intersecting) => common(),
        _ => None,
    }
}

/// Per-part motion: translation and relative scale change per box axis, about the box center.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Motion {
    t: Vec3,
    s: Vec3,
}

impl Motion {
    fn apply_point(&self, obb: &Obb, p: &Vec3) -> Vec3 {
        let local = obb.to_local(p);
        obb.to_world(&local.component_mul(&(Vec3::repeat(1.0) + self.s))) + self.t
    }

    fn apply_box(&self, obb: &Obb) -> Obb {
        Obb {
            center: obb.center + self.t,
            lengths: obb.lengths.component_mul(&(Vec3::repeat(1.0) + self.s)),
            axes: obb.axes,
        }
    }
}

/// Moves parts so adjacent ones meet: `meshes[i]` is part i's mesh in shape coordinates (moved
/// in place; `None` for a box-only part). Pairs are adjacent when their boxes and geometry are
/// within `contact_tol` diagonals and `keep_pair(a, b)` agrees. Boxes and meshes are updated.
pub fn dock(
    shape: &mut Shape,
    meshes: &mut [Option<Mesh>],
    opts: &DockingOptions,
    keep_pair: &dyn Fn(usize, usize) -> bool,
) -> DockingReport {
    let start = std::time::Instant::now();
    let n = shape.parts.len();
    let diag = shape.diagonal().max(1e-12);
    let tol = opts.contact_tol * diag;
    let boxes0 = shape.boxes();
    let meshes0: Vec<Option<Mesh>> = (0..n).map(|i| meshes.get(i).cloned().flatten()).collect();
    let geos0: Vec<Geo> = (0..n)
        .map(|i| Geo::new(&boxes0[i], meshes0[i].as_ref()))
        .collect();
    let mut pairs: Vec<(usize, usize, f64)> = Vec::new();
    for e in ContactGraph::build_abs(&boxes0, tol).edges {
        if !keep_pair(e.a, e.b) {
            continue;
        }
        let reach = opts.geometry_tol.max(opts.contact_tol) * diag;
        if let Some((_, _, d)) = closest(&geos0[e.a], &geos0[e.b], (&boxes0[e.a], &boxes0[e.b]), reach) {
            pairs.push((e.a, e.b, d));
        }
    }
    let mut report = DockingReport::default();
    if pairs.is_empty() {
        report.seconds = start.elapsed().as_secs_f64();
        return report;
    }
    // Symmetry rows: (generator, copy, linear map, axis permutation copy axis of gen axis j).
    let mut sym: Vec<(usize, usize, Matrix3<f64>, [usize; 3])> = Vec::new();
    if let Some(h) = &shape.hierarchy {
        for id in h.post_order() {
            let crate::structure::Node::Sym { symmetry, .. } = &h.nodes[id] else {
                continue;
            };
            for (k, g, c) in h.sym_instances(id) {
                if g >= n || c >= n {
                    continue;
                }
                let (lin, _) = symmetry.instance_map(k);
                let perm = [0, 1, 2].map(|j| {
                    let d = lin * boxes0[g].axes[j];
                    (0..3)
                        .max_by(|&x, &y| {
                            boxes0[c].axes[x]
                                .dot(&d)
                                .abs()
                                .total_cmp(&boxes0[c].axes[y].dot(&d).abs())
                        })
                        .unwrap_or(j)
                });
                sym.push((g, c, lin, perm));
            }
        }
    }
    let dof = if opts.scales { 6 } else { 3 };
    let stiff: Vec<f64> = shape
        .parts
        .iter()
        .map(|p| {
            if p.provenance.is_none() {
                opts.synthesized_factor
            } else {
                1.0
            }
        })
        .collect();
    let mut motion = vec![
        Motion {
            t: Vec3::zeros(),
            s: Vec3::zeros()
        };
        n
    ];
    let mut geos = geos0;
    let mut boxes = boxes0.clone();
    let mut gaps: Vec<f64> = pairs.iter().map(|p| p.2).collect();
    for _ in 0..opts.iterations {
        if gaps.iter().all(|&g| g <= 1e-9 * diag) {
            break;
        }
        let m = dof * n;
        // The normal equations by part blocks (sparse: parts meet few others).
        let mut blocks: HashMap<(usize, usize), nalgebra::SMatrix<f64, 6, 6>> = HashMap::new();
        let mut rhs = DVector::<f64>::zeros(m);
        // Adds w * |sum_k J_k x_k + r|^2 for a 3-vector residual, J_k 3 x dof on part k.
        let mut add = |terms: &[(usize, nalgebra::SMatrix<f64, 3, 6>)], r: Vec3, w: f64| {
            for (ka, ja) in terms {
                let ja = ja.columns(0, dof);
                for (kb, jb) in terms {
                    let jb = jb.columns(0, dof);
                    let block = ja.transpose() * jb * w;
                    let e = blocks.entry((*ka, *kb)).or_insert_with(nalgebra::SMatrix::zeros);
                    let mut v = e.view_mut((0, 0), (dof, dof));
                    v += block;
                }
                let mut v = rhs.rows_mut(ka * dof, dof);
                v -= ja.transpose() * r * w;
            }
        };
        let jac = |k: usize, p: &Vec3, sign: f64| {
            let mut j = nalgebra::SMatrix::<f64, 3, 6>::zeros();
            j.fixed_view_mut::<3, 3>(0, 0)
                .copy_from(&(Matrix3::identity() * sign));
            let local = boxes[k].to_local(p);
            for a in 0..3 {
                j.fixed_view_mut::<3, 1>(0, 3 + a)
                    .copy_from(&(boxes[k].axes[a] * local[a] * sign));
            }
            j
        };
        for &(a, b, _) in &pairs {
            let reach = opts.geometry_tol.max(opts.contact_tol) * diag * 2.0;
            let Some((p, q, _)) = closest(&geos[a], &geos[b], (&boxes[a], &boxes[b]), reach) else {
                continue;
            };
            add(&[(a, jac(a, &p, 1.0)), (b, jac(b, &q, -1.0))], p - q, 1.0);
        }
        for k in 0..n {
            let mut jt = nalgebra::SMatrix::<f64, 3, 6>::zeros();
            jt.fixed_view_mut::<3, 3>(0, 0).copy_from(&Matrix3::identity());
            add(&[(k, jt)], motion[k].t, opts.translation_weight * stiff[k]);
            if opts.scales {
                let mut js = nalgebra::SMatrix::<f64, 3, 6>::zeros();
                js.fixed_view_mut::<3, 3>(0, 3).copy_from(&Matrix3::identity());
                add(
                    &[(k, js)],
                    motion[k].s,
                    opts.scale_weight * stiff[k] * diag * diag,
                );
            }
        }
        for &(g, c, lin, perm) in &sym {
            let mut jc = nalgebra::SMatrix::<f64, 3, 6>::zeros();
            jc.fixed_view_mut::<3, 3>(0, 0).copy_from(&Matrix3::identity());
            let mut jg = nalgebra::SMatrix::<f64, 3, 6>::zeros();
            jg.fixed_view_mut::<3, 3>(0, 0).copy_from(&(-lin));
            add(
                &[(c, jc), (g, jg)],
                motion[c].t - lin * motion[g].t,
                opts.symmetry_weight,
            );
            if opts.scales {
                let mut jc = nalgebra::SMatrix::<f64, 3, 6>::zeros();
                let mut jg = nalgebra::SMatrix::<f64, 3, 6>::zeros();
                let mut r = Vec3::zeros();
                for j in 0..3 {
                    jc[(j, 3 + perm[j])] = 1.0;
                    jg[(j, 3 + j)] = -1.0;
                    r[j] = motion[c].s[perm[j]] - motion[g].s[j];
                }
                add(&[(c, jc), (g, jg)], r, opts.symmetry_weight * diag * diag);
            }
        }
        let Some(x) = solve_blocks(&blocks, &rhs, dof) else {
            break;
        };
        if x.iter().any(|v| !v.is_finite()) {
            break;
        }
        for (k, mk) in motion.iter_mut().enumerate() {
            mk.t += Vec3::new(x[k * dof], x[k * dof + 1], x[k * dof + 2]);
            if opts.scales {
                let s = Vec3::new(x[k * dof + 3], x[k * dof + 4], x[k * dof + 5]);
                let total =
                    (Vec3::repeat(1.0) + mk.s).component_mul(&(Vec3::repeat(1.0) + s)) - Vec3::repeat(1.0);
                mk.s = total.map(|v| v.clamp(-opts.max_scale, opts.max_scale));
            }
        }
        boxes = (0..n).map(|k| motion[k].apply_box(&boxes0[k])).collect();
        let moved: Vec<Option<Mesh>> = (0..n)
            .map(|k| {
                meshes0[k].as_ref().map(|m| Mesh {
                    positions: m
                        .positions
                        .iter()
                        .map(|p| motion[k].apply_point(&boxes0[k], p))
                        .collect(),
                    triangles: m.triangles.clone(),
                })
            })
            .collect();
        geos = (0..n).map(|k| Geo::new(&boxes[k], moved[k].as_ref())).collect();
        gaps = pairs
            .iter()
            .map(|&(a, b, _)| {
                closest(&geos[a], &geos[b], (&boxes[a], &boxes[b]), f64::MAX).map_or(f64::MAX, |c| c.2)
            })
            .collect();
    }
    // Write back.
    for k in 0..n {
        shape.parts[k].obb = boxes[k];
        if let (Some(slot), Some(m0)) = (meshes.get_mut(k), &meshes0[k]) {
            *slot = Some(Mesh {
                positions: m0
                    .positions
                    .iter()
                    .map(|p| motion[k].apply_point(&boxes0[k], p))
                    .collect(),
                triangles: m0.triangles.clone(),
            });
        }
    }
    let pct = |d: f64| 100.0 * d / diag;
    report.pairs = pairs
        .iter()
        .zip(&gaps)
        .map(|(&(a, b, before), &after)| DockedPair {
            a,
            b,
            gap_before_pct: pct(before),
            gap_after_pct: pct(after),
        })
        .collect();
    let stats = |v: Vec<f64>| {
        let max = v.iter().copied().fold(0.0f64, f64::max);
        (max, v.iter().sum::<f64>() / v.len() as f64)
    };
    (report.gap_before_max_pct, report.gap_before_mean_pct) =
        stats(report.pairs.iter().map(|p| p.gap_before_pct).collect());
    (report.gap_after_max_pct, report.gap_after_mean_pct) =
        stats(report.pairs.iter().map(|p| p.gap_after_pct).collect());
    report.max_translation_pct = motion.iter().map(|m| pct(m.t.norm())).fold(0.0, f64::max);
    report.max_scale_pct = motion.iter().map(|m| 100.0 * m.s.amax()).fold(0.0, f64::max);
    report.moved_parts = motion
        .iter()
        .zip(&boxes0)
        .filter(|(m, b)| pct(m.t.norm()) > 0.01 || 100.0 * m.s.amax() * b.lengths.max() / diag > 0.01)
        .count();
    report.seconds = start.elapsed().as_secs_f64();
    report
}

/// [`dock`] on a shape whose part meshes are files under `folder` (as the composition writes
/// them): reads them, docks, and writes the moved meshes back to the same files.
pub fn dock_mesh_files(
    shape: &mut Shape,
    folder: &Path,
    opts: &DockingOptions,
    keep_pair: &dyn Fn(usize, usize) -> bool,
) -> Result<DockingReport> {
    let mut meshes: Vec<Option<Mesh>> = shape
        .parts
        .iter()
        .map(|p| {
            p.mesh
                .as_ref()
                .map(|m| load_part_mesh(&folder.join(m)))
                .transpose()
        })
        .collect::<Result<_>>()?;
    let report = dock(shape, &mut meshes, opts, keep_pair);
    for (p, m) in shape.parts.iter().zip(&meshes) {
        if let (Some(rel), Some(m)) = (&p.mesh, m) {
            write_obj(folder.join(rel), m)?;
        }
    }
    Ok(report)
}

/// Which pairs may be docked: two parts from the same source only if their source boxes were
/// within `rel_tol` source diagonals of each other (parts that did not touch there should not
/// be pulled together); pairs across sources or with a synthesised part always.
pub fn source_contact_filter<'a>(
    composed: &'a Shape,
    sources: &'a [SourceGeometry<'a>],
    rel_tol: f64,
) -> impl Fn(usize, usize) -> bool + 'a {
    let by_id: HashMap<&str, &Shape> = sources.iter().map(|s| (s.shape.id.as_str(), s.shape)).collect();
    let diag: HashMap<&str, f64> = by_id.iter().map(|(k, s)| (*k, s.diagonal())).collect();
    move |a, b| {
        let (Some(pa), Some(pb)) = (
            composed.parts.get(a).and_then(|p| p.provenance.as_ref()),
            composed.parts.get(b).and_then(|p| p.provenance.as_ref()),
        ) else {
            return true;
        };
        if pa.shape != pb.shape {
            return true;
        }
        let Some(src) = by_id.get(pa.shape.as_str()) else {
            return true;
        };
        match (src.parts.get(pa.part), src.parts.get(pb.part)) {
            (Some(x), Some(y)) => {
                crate::geom::contact::box_distance(&x.obb, &y.obb) <= rel_tol * diag[pa.shape.as_str()]
            }
            _ => true,
        }
    }
}

/// Unknowns up to which the normal equations are solved densely (exactly as small shapes
/// always were); above, by a sparse Cholesky factorisation (a 1,000-part shape has 6,000).
const DENSE_UNKNOWNS: usize = 600;

/// Solves the block normal equations `H x = rhs` (`dof` unknowns per part); `None` when `H` is
/// not positive definite.
fn solve_blocks(
    blocks: &HashMap<(usize, usize), nalgebra::SMatrix<f64, 6, 6>>,
    rhs: &DVector<f64>,
    dof: usize,
) -> Option<DVector<f64>> {
    let m = rhs.len();
    if m <= DENSE_UNKNOWNS {
        let mut h = DMatrix::<f64>::zeros(m, m);
        for (&(a, b), blk) in blocks {
            h.view_mut((a * dof, b * dof), (dof, dof))
                .copy_from(&blk.view((0, 0), (dof, dof)));
        }
        return h.cholesky().map(|c| c.solve(rhs));
    }
    // Parts renumbered by reverse Cuthill-McKee so the factor stays narrow.
    let parts = m / dof;
    let rank = bandwidth_order(parts, blocks.keys().copied());
    let mut coo = nalgebra_sparse::CooMatrix::new(m, m);
    for (&(a, b), blk) in blocks {
        for i in 0..dof {
            for j in 0..dof {
                let v = blk[(i, j)];
                if v != 0.0 {
                    coo.push(rank[a] * dof + i, rank[b] * dof + j, v);
                }
            }
        }
    }
    let mut permuted = DMatrix::<f64>::zeros(m, 1);
    for k in 0..parts {
        for i in 0..dof {
            permuted[rank[k] * dof + i] = rhs[k * dof + i];
        }
    }
    let csc = nalgebra_sparse::CscMatrix::from(&coo);
    let chol = nalgebra_sparse::factorization::CscCholesky::factor(&csc).ok()?;
    let y = chol.solve(&permuted);
    let mut x = DVector::<f64>::zeros(m);
    for k in 0..parts {
        for i in 0..dof {
            x[k * dof + i] = y[rank[k] * dof + i];
        }
    }
    Some(x)
}

/// New index of every node of a graph (given by its edges) in reverse Cuthill-McKee order:
/// breadth first from a node of least degree, neighbours by degree, the whole order reversed.
fn bandwidth_order(n: usize, edges: impl Iterator<Item = (usize, usize)>) -> Vec<usize> {
    let mut adjacent: Vec<Vec<usize>> = vec![Vec::new(); n];
    for (a, b) in edges {
        if a != b && a < n && b < n {
            adjacent[a].push(b);
        }
    }
    for list in &mut adjacent {
        list.sort_unstable();
        list.dedup();
    }
    let degree: Vec<usize> = adjacent.iter().map(Vec::len).collect();
    let mut order = Vec::with_capacity(n);
    let mut seen = vec![false; n];
    let mut starts: Vec<usize> = (0..n).collect();
    starts.sort_by_key(|&k| (degree[k], k));
    for s in starts {
        if seen[s] {
            continue;
        }
        seen[s] = true;
        let mut queue = std::collections::VecDeque::from([s]);
        while let Some(v) = queue.pop_front() {
            order.push(v);
            let mut next: Vec<usize> = adjacent[v].iter().copied().filter(|&u| !seen[u]).collect();
            next.sort_by_key(|&u| (degree[u], u));
            for u in next {
                seen[u] = true;
                queue.push_back(u);
            }
        }
    }
    let mut rank = vec![0; n];
    for (k, &v) in order.iter().rev().enumerate() {
        rank[v] = k;
    }
    rank
}
