//! The part-assembly metrics of the field, so our results can be set beside those of PartNet
//! assembly (Li et al. 2020, Huang et al. 2020), Breaking Bad and StructureNet:
//!
//! - shape Chamfer distance (SCD) between point clouds sampled on the whole output and truth;
//! - part accuracy (PA): share of truth parts whose matched output part lies within a Chamfer
//!   threshold;
//! - connectivity accuracy (CA): share of truth contacts still closed in the output, a contact
//!   point being carried by each of the two parts' boxes;
//! - box Chamfer: SCD on the box surfaces (StructureNet's geometry distance on boxes).
//!
//! Normalisation: both shapes are scaled by one factor, 1 / the diagonal of the truth's
//! bounding box (placed boxes), with no translation or rotation alignment (the output must be
//! in the truth's frame). Chamfer distance is the sum of the two mean squared nearest-point
//! distances, as in the PartNet assembly code. Parts are placed boxes (each symmetry copy is
//! a part); output and truth parts correspond by [`match_boxes`]. Sampling is seeded, so the
//! numbers are the same for the same shapes wherever they are computed ([`assembly_scores`]
//! in the benchmarks and `scores eval` on saved files agree to the last digit).

use super::merge::match_boxes;
use crate::error::{Error, Result};
use crate::geom::contact::closest_points;
use crate::geom::{Mesh, Obb, Vec3};
use crate::io::export::{box_mesh, placed_parts};
use crate::structure::Shape;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;
use std::path::Path;

/// Sample counts and thresholds of the metrics.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct AssemblyOptions {
    /// Points sampled on each whole shape for SCD and box Chamfer.
    pub shape_points: usize,
    /// Points sampled on each part for PA.
    pub part_points: usize,
    /// PA: a part is placed right when its Chamfer distance to the truth part is below this
    /// (normalised units, squared distances: 0.01 as in PartNet assembly).
    pub part_threshold: f64,
    /// CA: two truth parts are in contact when their boxes come this close, and a contact is
    /// kept when the output carries the two contact points this close together (normalised
    /// units, 0.01 as in PartNet assembly).
    pub contact_threshold: f64,
}

impl Default for AssemblyOptions {
    fn default() -> Self {
        AssemblyOptions {
            shape_points: 2048,
            part_points: 512,
            part_threshold: 0.01,
            contact_threshold: 0.01,
        }
    }
}

impl AssemblyOptions {
    /// Checks the counts (1 to 100,000 points) and thresholds (positive, finite).
    pub fn validate(&self) -> Result<()> {
        for (name, n) in [
            ("shape points", self.shape_points),
            ("part points", self.part_points),
        ] {
            if !(1..=100_000).contains(&n) {
                return Err(Error::invalid(
                    format!("assembly metrics {name}"),
                    format!("must be 1 to 100000, got {n}"),
                ));
            }
        }
        for (name, t) in [
            ("part threshold", self.part_threshold),
            ("contact threshold", self.contact_threshold),
        ] {
            if !(t.is_finite() && t > 0.0) {
                return Err(Error::invalid(
                    format!("assembly metrics {name}"),
                    format!("must be a positive number, got {t}"),
                ));
            }
        }
        Ok(())
    }
}

/// The metrics of one output against its truth. Fractions are `None` when there is nothing to
/// count (no truth contacts for CA).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct AssemblyScores {
    /// Shape Chamfer distance on the geometry (part meshes where the shapes have them, boxes
    /// elsewhere).
    pub scd: f64,
    /// Shape Chamfer distance on the box surfaces.
    pub box_chamfer: f64,
    /// Part accuracy, 0..=1.
    pub part_accuracy: f64,
    /// Connectivity accuracy, 0..=1; `None` when the truth has no contacts.
    pub connectivity_accuracy: Option<f64>,
    /// Truth parts (placed boxes).
    pub parts: usize,
    /// Truth parts with a matched output part.
    pub matched: usize,
    /// Truth contacts.
    pub contacts: usize,
}

/// The triangles of each placed box of a shape, in [`Shape::placed_boxes`] order.
#[derive(Debug, Clone)]
pub struct Geometry {
    /// One mesh per placed box.
    pub meshes: Vec<Mesh>,
    /// Whether any mesh is a part's own mesh rather than its box.
    pub has_meshes: bool,
}

impl Geometry {
    /// Box surfaces only.
    pub fn boxes(shape: &Shape) -> Geometry {
        Geometry {
            meshes: shape.placed_boxes().iter().map(|b| box_mesh(&b.obb)).collect(),
            has_meshes: false,
        }
    }

    /// Each part's own mesh given in memory (by part index, shape coordinates; `None`: its
    /// box), placed for every symmetry copy.
    pub fn from_part_meshes(shape: &Shape, meshes: &[Option<Mesh>]) -> Geometry {
        let mut has_meshes = false;
        let meshes = shape
            .instances()
            .iter()
            .map(|inst| match meshes.get(inst.part).and_then(Option::as_ref) {
                Some(m) => {
                    has_meshes = true;
                    if inst.implied() {
                        m.transformed(&inst.transform())
                    } else {
                        m.clone()
                    }
                }
                None => box_mesh(&inst.obb),
            })
            .collect();
        Geometry { meshes, has_meshes }
    }

    /// Part meshes where parts have them (paths relative to `folder`, the shape file's folder),
    /// boxes elsewhere.
    pub fn load(shape: &Shape, folder: &Path) -> Result<Geometry> {
        let parts = placed_parts(shape, Some(folder), true)?;
        let has_meshes = parts.iter().any(|p| p.from_mesh);
        Ok(Geometry {
            meshes: parts.into_iter().map(|p| p.mesh).collect(),
            has_meshes,
        })
    }
}

/// Seed of all sampling: fixed, so any two runs on the same shapes agree.
const SAMPLING_SEED: u64 = 0x5C0E_5A55_E3B1_0000;

/// `n` points uniformly on the surface of `meshes` (by area), scaled by `scale`.
fn sample(meshes: &[&Mesh], n: usize, scale: f64, seed: u64) -> Vec<Vec3> {
    let mut tris: Vec<(usize, usize)> = Vec::new();
    let mut cumulative = Vec::new();
    let mut total = 0.0;
    for (m, mesh) in meshes.iter().enumerate() {
        for t in 0..mesh.triangles.len() {
            let [a, b, c] = mesh.triangles[t].map(|i| mesh.positions[i as usize]);
            let area = 0.5 * (b - a).cross(&(c - a)).norm();
            if area.is_finite() && area > 0.0 {
                total += area;
                tris.push((m, t));
                cumulative.push(total);
            }
        }
    }
    if tris.is_empty() {
        // Degenerate geometry: its vertices are the best sample there is.
        return meshes
            .iter()
            .flat_map(|m| m.positions.iter().map(|p| p * scale))
            .take(n)
            .collect();
    }
    let mut rng = ChaCha8Rng::seed_from_u64(SAMPLING_SEED ^ seed);
    (0..n)
        .map(|_| {
            let r = rng.random::<f64>() * total;
            let k = cumulative.partition_point(|&c| c < r).min(tris.len() - 1);
            let (m, t) = tris[k];
            let mesh = meshes[m];
            let [a, b, c] = mesh.triangles[t].map(|i| mesh.positions[i as usize]);
            let (mut u, mut v) = (rng.random::<f64>(), rng.random::<f64>());
            if u + v > 1.0 {
                u = 1.0 - u;
                v = 1.0 - v;
            }
            (a + (b - a) * u + (c - a) * v) * scale
        })
        .collect()
}

/// Mean over `from` of the squared distance to the nearest point of `to`. Brute force over
/// `to` laid out as three f32 arrays, which the compiler vectorises: the clouds are a few
/// thousand points, where this beats building a tree.
fn mean_nearest_squared(from: &[Vec3], to: &[Vec3]) -> f64 {
    let xs: Vec<f32> = to.iter().map(|q| q.x as f32).collect();
    let ys: Vec<f32> = to.iter().map(|q| q.y as f32).collect();
    let zs: Vec<f32> = to.iter().map(|q| q.z as f32).collect();
    let sum: f64 = from
        .iter()
        .map(|p| {
            let (px, py, pz) = (p.x as f32, p.y as f32, p.z as f32);
            let mut best = f32::INFINITY;
            for ((x, y), z) in xs.iter().zip(&ys).zip(&zs) {
                let d = (x - px) * (x - px) + (y - py) * (y - py) + (z - pz) * (z - pz);
                best = if d < best { d } else { best };
            }
            f64::from(best)
        })
        .sum();
    sum / from.len() as f64
}

/// Chamfer distance: the sum of the two mean squared nearest-point distances; infinite when
/// either cloud is empty.
pub fn chamfer_distance(a: &[Vec3], b: &[Vec3]) -> f64 {
    if a.is_empty() || b.is_empty() {
        return f64::INFINITY;
    }
    mean_nearest_squared(a, b) + mean_nearest_squared(b, a)
}

/// Diagonal of the bounding box of the placed boxes (1 for an empty shape).
fn diagonal(boxes: &[Obb]) -> f64 {
    crate::geom::obb::bounds_of(boxes)
        .map(|(lo, hi)| (hi - lo).norm())
        .filter(|d| d.is_finite() && *d > 0.0)
        .unwrap_or(1.0)
}

/// A point of `from` written in the box's own frame, each coordinate a share of the half
/// length (so a box that was resized carries the point to the same place on it).
fn to_box_coords(from: &Obb, p: &Vec3) -> Vec3 {
    let local = from.to_local(p);
    let h = from.half_lengths();
    Vec3::new(
        local.x / h.x.max(1e-12),
        local.y / h.y.max(1e-12),
        local.z / h.z.max(1e-12),
    )
}

fn from_box_coords(to: &Obb, u: &Vec3) -> Vec3 {
    let h = to.half_lengths();
    to.to_world(&Vec3::new(u.x * h.x, u.y * h.y, u.z * h.z))
}

/// Scores `output` against `truth` (see the module docs). `output_geometry` and
/// `truth_geometry` hold one mesh per placed box of each ([`Geometry::boxes`] or
/// [`Geometry::load`]).
pub fn assembly_scores(
    output: &Shape,
    output_geometry: &Geometry,
    truth: &Shape,
    truth_geometry: &Geometry,
    opts: &AssemblyOptions,
) -> Result<AssemblyScores> {
    opts.validate()?;
    let m = match_boxes(output, truth);
    for (name, shape, boxes, geometry) in [
        ("output", output, &m.output_boxes, output_geometry),
        ("truth", truth, &m.truth_boxes, truth_geometry),
    ] {
        if geometry.meshes.len() != boxes.len() {
            return Err(Error::invalid(
                format!("{name} shape {}", shape.id),
                format!(
                    "geometry has {} meshes for {} placed boxes",
                    geometry.meshes.len(),
                    boxes.len()
                ),
            ));
        }
    }
    let truth_obbs: Vec<Obb> = m.truth_boxes.iter().map(|b| b.obb).collect();
    let out_obbs: Vec<Obb> = m.output_boxes.iter().map(|b| b.obb).collect();
    let scale = 1.0 / diagonal(&truth_obbs);
    let whole = |g: &Geometry, seed: u64| {
        let all: Vec<&Mesh> = g.meshes.iter().collect();
        sample(&all, opts.shape_points, scale, seed)
    };
    let scd = chamfer_distance(&whole(output_geometry, 1), &whole(truth_geometry, 2));
    let box_chamfer = if !output_geometry.has_meshes && !truth_geometry.has_meshes {
        scd
    } else {
        chamfer_distance(
            &whole(&Geometry::boxes(output), 1),
            &whole(&Geometry::boxes(truth), 2),
        )
    };
    let mut accurate = 0;
    for (t, o) in m.truth_match.iter().enumerate() {
        let Some(o) = *o else { continue };
        let seed = 1000 + 2 * t as u64;
        let a = sample(&[&output_geometry.meshes[o]], opts.part_points, scale, seed);
        let b = sample(&[&truth_geometry.meshes[t]], opts.part_points, scale, seed + 1);
        if chamfer_distance(&a, &b) < opts.part_threshold {
            accurate += 1;
        }
    }
    let mut contacts = 0;
    let mut kept = 0;
    for i in 0..truth_obbs.len() {
        for j in i + 1..truth_obbs.len() {
            let (a, b) = (&truth_obbs[i], &truth_obbs[j]);
            let cp = closest_points(a, b);
            if cp.distance * scale >= opts.contact_threshold {
                continue;
            }
            contacts += 1;
            let (Some(oi), Some(oj)) = (m.truth_match[i], m.truth_match[j]) else {
                continue;
            };
            let point = (cp.on_a + cp.on_b) * 0.5;
            let oa = out_obbs[oi].relabeled_like(a);
            let ob = out_obbs[oj].relabeled_like(b);
            let pa = from_box_coords(&oa, &to_box_coords(a, &point));
            let pb = from_box_coords(&ob, &to_box_coords(b, &point));
            if (pa - pb).norm() * scale < opts.contact_threshold {
                kept += 1;
            }
        }
    }
    let parts = truth_obbs.len();
    Ok(AssemblyScores {
        scd,
        box_chamfer,
        part_accuracy: if parts == 0 {
            1.0
        } else {
            accurate as f64 / parts as f64
        },
        connectivity_accuracy: (contacts > 0).then(|| kept as f64 / contacts as f64),
        parts,
        matched: m.truth_match.iter().filter(|o| o.is_some()).count(),
        contacts,
    })
}

/// [`assembly_scores`] on box geometry (shapes without meshes, as in StructMerge).
pub fn box_assembly_scores(output: &Shape, truth: &Shape, opts: &AssemblyOptions) -> Result<AssemblyScores> {
    assembly_scores(
        output,
        &Geometry::boxes(output),
        truth,
        &Geometry::boxes(truth),
        opts,
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::structure::{Part, Provenance};

    fn chair() -> Shape {
        let boxes = [
            Obb::axis_aligned(Vec3::new(0.0, 0.5, 0.0), Vec3::new(1.0, 0.1, 1.0)),
            Obb::axis_aligned(Vec3::new(0.0, 1.0, -0.45), Vec3::new(1.0, 0.9, 0.1)),
            Obb::axis_aligned(Vec3::new(0.4, 0.225, 0.4), Vec3::new(0.1, 0.45, 0.1)),
            Obb::axis_aligned(Vec3::new(-0.4, 0.225, 0.4), Vec3::new(0.1, 0.45, 0.1)),
        ];
        Shape {
            id: "truth".into(),
            category: None,
            parts: boxes.iter().map(|b| Part::from_obb(*b)).collect(),
            hierarchy: None,
        }
    }

    fn copy_of(truth: &Shape) -> Shape {
        let mut out = truth.clone();
        out.id = "out".into();
        for (i, p) in out.parts.iter_mut().enumerate() {
            p.provenance = Some(Provenance {
                shape: truth.id.clone(),
                part: i,
            });
        }
        out
    }

    #[test]
    fn identical_shapes_score_perfectly() {
        let truth = chair();
        let s = box_assembly_scores(&copy_of(&truth), &truth, &AssemblyOptions::default()).unwrap();
        // Two independent samplings of the same surface: small, not zero.
        assert!(s.scd < 2e-3, "{s:?}");
        assert_eq!(s.part_accuracy, 1.0);
        // seat-back, seat-leg twice (legs and back do not touch).
        assert_eq!(s.contacts, 3);
        assert_eq!(s.connectivity_accuracy, Some(1.0));
        assert_eq!(s.matched, 4);
    }

    #[test]
    fn a_moved_leg_breaks_its_contact_and_its_part() {
        let truth = chair();
        let mut out = copy_of(&truth);
        // 0.3 sideways (0.15 of the diagonal): off the seat, far beyond both thresholds.
        out.parts[2].obb = out.parts[2].obb.translated(&Vec3::new(0.3, 0.0, 0.0));
        let s = box_assembly_scores(&out, &truth, &AssemblyOptions::default()).unwrap();
        assert_eq!(s.part_accuracy, 0.75);
        assert_eq!(s.connectivity_accuracy, Some(2.0 / 3.0));
        let same = box_assembly_scores(&copy_of(&truth), &truth, &AssemblyOptions::default()).unwrap();
        assert!(s.scd > same.scd, "{} vs {}", s.scd, same.scd);
    }

    #[test]
    fn a_missing_part_counts_as_wrong() {
        let truth = chair();
        let mut out = copy_of(&truth);
        out.parts.truncate(3);
        let s = box_assembly_scores(&out, &truth, &AssemblyOptions::default()).unwrap();
        assert_eq!(s.matched, 3);
        assert_eq!(s.part_accuracy, 0.75);
        assert_eq!(s.connectivity_accuracy, Some(2.0 / 3.0));
    }

    #[test]
    fn a_uniformly_resized_shape_keeps_its_contacts() {
        // CA carries contact points by the parts' boxes: a seat made wider keeps its legs
        // attached if the legs move with its corners.
        let truth = chair();
        let mut out = copy_of(&truth);
        out.parts[0].obb.lengths.x = 1.02;
        let s = box_assembly_scores(&out, &truth, &AssemblyOptions::default()).unwrap();
        assert_eq!(s.connectivity_accuracy, Some(1.0));
    }

    #[test]
    fn chamfer_of_known_clouds() {
        let a = [Vec3::zeros(), Vec3::new(1.0, 0.0, 0.0)];
        let b = [Vec3::new(0.0, 0.5, 0.0)];
        // a -> b: (0.25 + 1.25) / 2; b -> a: 0.25.
        assert!((chamfer_distance(&a, &b) - 1.0).abs() < 1e-6);
        assert!(chamfer_distance(&a, &[]).is_infinite());
    }

    #[test]
    fn sampling_is_area_weighted_and_seeded() {
        let small = box_mesh(&Obb::axis_aligned(Vec3::zeros(), Vec3::new(1.0, 1.0, 1.0)));
        let big = box_mesh(&Obb::axis_aligned(
            Vec3::new(10.0, 0.0, 0.0),
            Vec3::new(3.0, 3.0, 3.0),
        ));
        let pts = sample(&[&small, &big], 10_000, 1.0, 7);
        let on_big = pts.iter().filter(|p| p.x > 5.0).count() as f64 / 1e4;
        assert!((on_big - 0.9).abs() < 0.02, "{on_big}");
        assert_eq!(pts, sample(&[&small, &big], 10_000, 1.0, 7));
    }

    #[test]
    fn bad_options_are_refused() {
        let truth = chair();
        let opts = AssemblyOptions {
            part_threshold: f64::NAN,
            ..Default::default()
        };
        let e = box_assembly_scores(&truth, &truth, &opts)
            .unwrap_err()
            .to_string();
        assert!(e.contains("part threshold"), "{e}");
    }
}
