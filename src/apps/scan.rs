//! Scan completion (the paper's second application): a segmented point scan with parts
//! missing becomes boxes (one fitted to each segment), a hierarchy is built over them, and SCORES
//! composes them, adding the parts the prior and the shape's symmetries ask for.
//!
//! Scan files are text, one point a line: `x y z label` (spaces, tabs or commas between; `#`
//! starts a comment), or PLY point clouds with a per-vertex label (`.ply`, see
//! [`crate::io::ply`]). The label is the point's segment (the paper segments scans with Sung et
//! al.'s supervised clustering; any segmentation will do).

use crate::error::{Error, Result};
use crate::geom::fit::fit_points;
use crate::geom::{Obb, Vec3};
use crate::structure::builder::{build_hierarchy, BuildOptions};
use crate::structure::{Part, Shape};
use rand::Rng;
use rand_distr::{Distribution, Normal};
use std::collections::BTreeMap;
use std::path::Path;

/// Points with segment labels.
#[derive(Debug, Clone, PartialEq)]
pub struct Scan {
    /// Point positions, in the shape's units.
    pub points: Vec<Vec3>,
    /// Segment label of each point, parallel to `points`.
    pub labels: Vec<u32>,
}

/// Most points a scan file may hold.
pub const MAX_SCAN_POINTS: usize = 10_000_000;

/// Reads a scan file: a `.ply` point cloud with a per-vertex label ([`crate::io::ply`]), or
/// else text with one `x y z label` line per point (`#` starts a comment).
pub fn read_scan(path: &Path) -> Result<Scan> {
    if path.extension().is_some_and(|e| e.eq_ignore_ascii_case("ply")) {
        let (points, labels) = crate::io::ply::read_labelled_points(path)?;
        if points.len() > MAX_SCAN_POINTS {
            return Err(Error::invalid(
                path.display().to_string(),
                format!("more than {MAX_SCAN_POINTS} points"),
            ));
        }
        return Ok(Scan { points, labels });
    }
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    parse_scan(&text).map_err(|(line, m)| Error::invalid(format!("{}:{line}", path.display()), m))
}

fn parse_scan(text: &str) -> std::result::Result<Scan, (usize, String)> {
    let mut scan = Scan {
        points: vec![],
        labels: vec![],
    };
    for (i, raw) in text.lines().enumerate() {
        let line = raw.split('#').next().unwrap_or("").trim();
        if line.is_empty() {
            continue;
        }
        let fields: Vec<&str> = line
            .split(|c: char| c.is_whitespace() || c == ',')
            .filter(|f| !f.is_empty())
            .collect();
        if fields.len() != 4 {
            return Err((
                i + 1,
                format!("expected `x y z label`, found {} fields", fields.len()),
            ));
        }
        let mut xyz = [0.0; 3];
        for k in 0..3 {
            xyz[k] = fields[k]
                .parse::<f64>()
                .ok()
                .filter(|v| v.is_finite() && v.abs() <= crate::geom::obb::MAX_COORDINATE)
                .ok_or_else(|| {
                    (
                        i + 1,
                        format!(
                            "{:?} is not a finite number of at most {:e}",
                            fields[k],
                            crate::geom::obb::MAX_COORDINATE
                        ),
                    )
                })?;
        }
        let label = fields[3].parse::<u32>().map_err(|_| {
            (
                i + 1,
                format!("label {:?} is not a non-negative integer", fields[3]),
            )
        })?;
        scan.points.push(Vec3::new(xyz[0], xyz[1], xyz[2]));
        scan.labels.push(label);
        if scan.points.len() > MAX_SCAN_POINTS {
            return Err((i + 1, format!("more than {MAX_SCAN_POINTS} points")));
        }
    }
    if scan.points.is_empty() {
        return Err((0, "no points".into()));
    }
    Ok(scan)
}

/// Writes a scan file.
pub fn write_scan(path: &Path, scan: &Scan) -> Result<()> {
    let mut s = String::from("# x y z label\n");
    for (p, l) in scan.points.iter().zip(&scan.labels) {
        s.push_str(&format!("{:.6} {:.6} {:.6} {l}\n", p.x, p.y, p.z));
    }
    crate::error::write_file(path, s.as_bytes())
}

/// Boxes from a scan: one fitted box per segment with at least `min_points` points, and a
/// hierarchy built over them. Returns the shape and the labels skipped for having too few points.
pub fn boxes_from_scan(scan: &Scan, id: &str, min_points: usize) -> Result<(Shape, Vec<u32>)> {
    let mut segments: BTreeMap<u32, Vec<Vec3>> = BTreeMap::new();
    for (p, l) in scan.points.iter().zip(&scan.labels) {
        segments.entry(*l).or_default().push(*p);
    }
    let mut skipped = Vec::new();
    let mut parts = Vec::new();
    for (label, points) in &segments {
        if points.len() < min_points.max(4) {
            skipped.push(*label);
            continue;
        }
        let obb = fit_points(points)
            .map_err(|e| Error::invalid(format!("segment {label}"), format!("cannot fit a box: {e}")))?;
        let mut part = Part::from_obb(obb);
        part.label = Some(format!("segment {label}"));
        parts.push(part);
    }
    if parts.len() < 2 {
        return Err(Error::invalid(
            "scan",
            format!(
                "{} segment(s) with at least {} points: composition needs two",
                parts.len(),
                min_points.max(4)
            ),
        ));
    }
    let boxes: Vec<Obb> = parts.iter().map(|p| p.obb).collect();
    let h = build_hierarchy(&boxes, &BuildOptions::default());
    let shape = Shape::new(id, parts, Some(h));
    shape.validate()?;
    Ok((shape, skipped))
}

/// A synthetic scan of a shape: points on the surfaces of its placed boxes (symmetry instances
/// included), `density` points per unit area (at least 20 a box), each box its own segment,
/// the boxes listed in `missing` (indices into [`Shape::placed_boxes`]) left out, Gaussian noise
/// of `noise` times the diagonal on every coordinate.
pub fn sample_scan(shape: &Shape, missing: &[usize], density: f64, noise: f64, rng: &mut impl Rng) -> Scan {
    let diag = shape.diagonal();
    let n = Normal::new(0.0, 1.0).expect("unit normal");
    let mut scan = Scan {
        points: vec![],
        labels: vec![],
    };
    for (i, b) in shape.placed_boxes().iter().enumerate() {
        if missing.contains(&i) {
            continue;
        }
        let l = b.obb.lengths;
        let faces = [l.y * l.z, l.x * l.z, l.x * l.y];
        let area = 2.0 * faces.iter().sum::<f64>();
        let count = ((area * density) as usize).max(20);
        for _ in 0..count {
            // A face by area, then a point on it, in the box's unit frame.
            let mut r = rng.random_range(0.0..faces.iter().sum::<f64>());
            let mut axis = 0;
            while axis < 2 && r > faces[axis] {
                r -= faces[axis];
                axis += 1;
            }
            let mut local = Vec3::new(
                rng.random_range(-0.5..0.5),
                rng.random_range(-0.5..0.5),
                rng.random_range(-0.5..0.5),
            );
            local[axis] = if rng.random_bool(0.5) { 0.5 } else { -0.5 };
            let p = b.obb.to_world(&local.component_mul(&l));
            let jitter = Vec3::new(n.sample(rng), n.sample(rng), n.sample(rng)) * (noise * diag);
            scan.points.push(p + jitter);
            scan.labels.push(i as u32);
        }
    }
    scan
}

/// One scan-completion trial of the benchmark.
#[derive(Debug, Clone, serde::Serialize)]
pub struct ScanTrial {
    /// Id of the true shape scanned.
    pub shape: String,
    /// "missing-lowest" (the box reaching lowest, a leg on chairs, left unscanned) or "complete".
    pub case: String,
    /// Placed boxes of the truth (symmetry instances included).
    pub truth_boxes: usize,
    /// Placed boxes fitted to the scan's segments.
    pub fitted_boxes: usize,
    /// Placed boxes after composition.
    pub output_boxes: usize,
    /// Whether the output has as many placed boxes as the truth.
    pub restored: bool,
    /// [`crate::apps::evolve::shape_distance`] to the truth, of the fitted boxes and of the output.
    pub distance_fitted: f64,
    /// [`crate::apps::evolve::shape_distance`] from the output to the truth.
    pub distance_output: f64,
    /// Structural edits composition made, one line each (parts added, removed, re-synthesised).
    pub changes: Vec<String>,
}

/// Scans `truth` (leaving out the lowest box when `drop_lowest`), fits boxes, composes them and
/// compares with the truth. Returns the trial, the fitted shape and the output (both in the
/// scan's frame).
pub fn completion_trial(
    model: &dyn crate::compose::optimize::CompositionModel,
    truth: &Shape,
    drop_lowest: bool,
    density: f64,
    noise: f64,
    opts: &crate::compose::optimize::ComposeOptions,
    rng: &mut impl Rng,
) -> Result<(ScanTrial, Shape, Shape)> {
    use crate::compose::init::Source;
    let placed = truth.placed_boxes();
    let lowest = placed
        .iter()
        .enumerate()
        .min_by(|a, b| {
            let low = |o: &Obb| o.corners().iter().map(|c| c.y).fold(f64::INFINITY, f64::min);
            low(&a.1.obb).total_cmp(&low(&b.1.obb))
        })
        .map(|(i, _)| i);
    let missing: Vec<usize> = if drop_lowest {
        lowest.into_iter().collect()
    } else {
        vec![]
    };
    let scan = sample_scan(truth, &missing, density, noise, rng);
    let (mut fitted, _) = boxes_from_scan(&scan, &format!("{}-scan", truth.id), 10)?;
    fitted.category = truth.category.clone();
    // One scan, placed as scanned: its holes show in the whole shape (one source), and
    // nothing is attached (the boxes are where the scan put them).
    let opts = crate::compose::ComposeOptions {
        attach: false,
        ..opts.clone()
    };
    let (_, c) = crate::compose::compose_sources(model, &[Source::whole(&fitted)], &opts)?;
    // Back to the scan's frame (assembly centred the fitted boxes on their bounds).
    let (lo, hi) = fitted.bounds();
    let centre = (lo + hi) * 0.5;
    let mut output = c.shape;
    for p in &mut output.parts {
        p.obb.center += centre;
    }
    if let Some(h) = &mut output.hierarchy {
        h.translate_groups(&|_| true, &centre);
    }
    let trial = ScanTrial {
        shape: truth.id.clone(),
        case: if drop_lowest { "missing-lowest" } else { "complete" }.into(),
        truth_boxes: placed.len(),
        fitted_boxes: fitted.placed_boxes().len(),
        output_boxes: output.placed_boxes().len(),
        restored: output.placed_boxes().len() == placed.len(),
        distance_fitted: crate::apps::evolve::shape_distance(&fitted, truth),
        distance_output: crate::apps::evolve::shape_distance(&output, truth),
        changes: c.changes.iter().map(ToString::to_string).collect(),
    };
    Ok((trial, fitted, output))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::structure::synthetic::chair;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    fn sample_chair() -> Shape {
        let boxes = chair(true).boxes;
        let h = build_hierarchy(&boxes, &BuildOptions::default());
        Shape::new(
            "chair",
            boxes.iter().map(|b| Part::from_obb(*b)).collect(),
            Some(h),
        )
    }

    #[test]
    fn scan_files_round_trip_and_bad_lines_are_named() {
        let dir = tempfile::tempdir().unwrap();
        let s = Scan {
            points: vec![Vec3::new(0.5, -1.0, 2.0), Vec3::new(0.0, 0.25, 1.0)],
            labels: vec![3, 7],
        };
        let path = dir.path().join("scan.xyz");
        write_scan(&path, &s).unwrap();
        assert_eq!(read_scan(&path).unwrap(), s);
        assert_eq!(
            parse_scan("1,2,3,4 # a comment\n\n5 6 7 8").unwrap().labels,
            vec![4, 8]
        );
        for (bad, line, what) in [
            ("1 2 3 0\n1 2 3", 2, "fields"),
            ("1 2 nan 0", 1, "finite"),
            ("1 2 3 -1", 1, "label"),
            ("# nothing\n", 0, "no points"),
        ] {
            let (l, m) = parse_scan(bad).unwrap_err();
            assert_eq!(l, line, "{bad:?}");
            assert!(m.contains(what), "{m}");
        }
        std::fs::write(&path, "1 2 x 0\n").unwrap();
        let err = read_scan(&path).unwrap_err().to_string();
        assert!(err.contains("scan.xyz:1") && err.contains("\"x\""), "{err}");
    }

    #[test]
    fn boxes_fitted_to_a_clean_scan_are_the_shape_s_boxes() {
        let shape = sample_chair();
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let scan = sample_scan(&shape, &[], 2000.0, 0.0, &mut rng);
        let (boxes, skipped) = boxes_from_scan(&scan, "scan", 10).unwrap();
        assert!(skipped.is_empty());
        let truth = shape.placed_boxes();
        assert_eq!(boxes.parts.len(), truth.len());
        // Every fitted box is close to its box (points on all six faces pin it down).
        for (p, t) in boxes.parts.iter().zip(&truth) {
            assert!(
                p.obb.corner_distance(&t.obb) < 0.02 * shape.diagonal(),
                "{:?} vs {:?}",
                p.obb,
                t.obb
            );
        }
        // The builder finds the chair's symmetries again.
        assert!(boxes.hierarchy.as_ref().unwrap().type_counts().2 >= 1);
    }

    #[test]
    fn missing_boxes_leave_no_points_and_thin_segments_are_skipped() {
        let shape = sample_chair();
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let scan = sample_scan(&shape, &[2, 3], 500.0, 0.005, &mut rng);
        assert!(scan.labels.iter().all(|&l| l != 2 && l != 3));
        let (boxes, _) = boxes_from_scan(&scan, "scan", 10).unwrap();
        assert_eq!(boxes.parts.len(), shape.placed_boxes().len() - 2);
        let few = Scan {
            points: vec![Vec3::zeros(); 5],
            labels: vec![0, 0, 0, 1, 1],
        };
        let err = boxes_from_scan(&few, "few", 10).unwrap_err().to_string();
        assert!(err.contains("needs two"), "{err}");
    }
}
