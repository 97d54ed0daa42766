//! `scores complete` as a user runs it: a synthetic scan of a chair with a leg left unscanned.

use rand::SeedableRng;
use scores::apps::scan::{sample_scan, write_scan};
use scores::structure::builder::{build_hierarchy, BuildOptions};
use scores::structure::synthetic::chair;
use scores::structure::{Part, Shape};
use std::path::Path;
use std::process::Command;

#[test]
fn a_scan_missing_a_leg_is_completed_and_bad_scans_are_named() {
    let model = Path::new(env!("CARGO_MANIFEST_DIR")).join("models/chair");
    assert!(
        model.join("config.json").exists(),
        "no model at {}",
        model.display()
    );
    let tmp = tempfile::tempdir().unwrap();
    let boxes = chair(false).boxes;
    let h = build_hierarchy(&boxes, &BuildOptions::default());
    let truth = Shape::new(
        "chair",
        boxes.iter().map(|b| Part::from_obb(*b)).collect(),
        Some(h),
    );
    let placed = truth.placed_boxes();
    // The lowest box is a leg.
    let lowest = (0..placed.len())
        .min_by(|&a, &b| placed[a].obb.center.y.total_cmp(&placed[b].obb.center.y))
        .unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
    let scan = sample_scan(&truth, &[lowest], 600.0, 0.002, &mut rng);
    write_scan(&tmp.path().join("scan.xyz"), &scan).unwrap();
    let run = |args: &[&str]| {
        Command::new(env!("CARGO_BIN_EXE_scores"))
            .args(args)
            .current_dir(tmp.path())
            .output()
            .unwrap()
    };
    let m = model.to_str().unwrap();
    let o = run(&["complete", "--scan", "scan.xyz", "--model", m, "-o", "out"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(tmp.path().join("out/report.json")).unwrap()).unwrap();
    assert_eq!(report["input_parts"].as_u64().unwrap() as usize, placed.len() - 1);
    assert_eq!(
        report["output_parts"].as_u64().unwrap() as usize,
        placed.len(),
        "{report}"
    );
    assert!(
        report["changes"][0].as_str().unwrap().contains("symmetry"),
        "{report}"
    );
    // The added box stands where the leg was.
    let composed = scores::io::load_shape(tmp.path().join("out/composed.json")).unwrap();
    let added = report["added"][0]["index"].as_u64().unwrap() as usize;
    let got = composed.parts[added].obb;
    // Output is in the scan's frame: the new leg is where the unscanned one was.
    let d = got.corner_distance(&placed[lowest].obb);
    assert!(
        d < 0.05 * truth.diagonal(),
        "{got:?} vs {:?} ({d})",
        placed[lowest].obb
    );
    // Again into the same folder: refused.
    let o = run(&["complete", "--scan", "scan.xyz", "--model", m, "-o", "out"]);
    assert!(!o.status.success());
    // A bad scan names its file and line.
    std::fs::write(tmp.path().join("bad.xyz"), "0 0 0 1\n0 0 zero 1\n").unwrap();
    let o = run(&["complete", "--scan", "bad.xyz", "--model", m, "-o", "out2"]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("bad.xyz:2"), "{err}");
}
