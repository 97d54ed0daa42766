//! The GRASS importer on the real chairs (needs the shared data: fails without it unless SCORES_SKIP_DATA_TESTS is set).

use scores::geom::Vec3;
use scores::io::grass::{self, GrassData};
use scores::io::{DatasetIndex, ImportOptions, Split};
use std::path::PathBuf;
use std::process::Command;

fn grass_dir() -> Option<PathBuf> {
    scores::shared_data_for_test(&format!("grass-chairs/{}", grass::OP_FILE))
        .map(|f| f.parent().unwrap().to_path_buf())
}

/// Source box `slot` of shape `shape`, with axes normalised the way the importer must.
fn source_box(data: &GrassData, shape: usize, slot: usize) -> [f64; 12] {
    let mut p = data.box_params(shape, slot);
    for k in [6, 9] {
        let n = Vec3::new(p[k], p[k + 1], p[k + 2]).norm();
        for v in &mut p[k..k + 3] {
            *v /= n;
        }
    }
    p
}

/// Stored parameters equal the source column: centers and lengths exactly, axes as unit
/// vectors (axis 2 may also move by the source's own deviation from orthogonality).
fn assert_box_matches(stored: &[f64; 12], src: &[f64; 12], what: &str) {
    let a1 = Vec3::new(src[6], src[7], src[8]);
    let a2 = Vec3::new(src[9], src[10], src[11]);
    let ortho = a1.dot(&a2).abs();
    for k in 0..12 {
        let tol = if k >= 9 { 1e-6 + ortho } else { 1e-6 };
        assert!(
            (stored[k] - src[k]).abs() <= tol,
            "{what}: parameter {k} is {} in the file written, {} in the source",
            stored[k],
            src[k]
        );
    }
    for k in 0..6 {
        assert_eq!(stored[k], src[k], "{what}: center/length {k} not exact");
    }
}

#[test]
fn imports_the_grass_chairs() {
    let Some(dir) = grass_dir() else { return };
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("ds");
    let opts = ImportOptions::default();
    let report = grass::import(&dir, &out, &opts).unwrap();
    let idx = &report.index;

    // 2460 shapes, one exact duplicate (2138 repeats 2136).
    assert_eq!(idx.shapes.len(), 2459);
    assert_eq!(idx.skipped.len(), 1);
    assert_eq!(idx.skipped[0].source, "shape 2138 (grass-2138)");
    assert!(idx.skipped[0].reason.contains("shape 2136"));
    assert!(report.notes[0].contains("2138") && report.notes[0].contains("2136"));
    assert!(idx.shapes.iter().all(|e| e.category.as_deref() == Some("chair")));

    let test = idx.entries(Some(Split::Test)).count();
    let share = test as f64 / idx.shapes.len() as f64;
    assert!((share - 0.2).abs() < 0.03, "test share {share}");

    // Symmetry census (see the notes).
    let data = GrassData::read(&dir).unwrap();
    let decoded = grass::decode_all(&data, &opts).unwrap();
    let s = &decoded.stats;
    assert_eq!((s.reflect, s.rotate, s.translate), (4042, 768, 100));
    assert_eq!(s.zero_step.len(), 30);
    assert_eq!(s.with_dropped_boxes.len(), 19);

    // Boxes in the written files equal the source columns.
    let back = DatasetIndex::load(&out).unwrap();
    assert_eq!(&back, idx);
    for i in [0usize, 1, 777, 1142, 2125, 2459] {
        let entry = back.shapes.iter().find(|e| e.id == grass::shape_id(i)).unwrap();
        let shape = scores::io::load_shape(out.join(&entry.file)).unwrap();
        assert_eq!(shape.id, entry.id);
        for (k, part) in shape.parts.iter().enumerate() {
            let prov = part.provenance.as_ref().unwrap();
            assert_eq!(prov.shape, shape.id);
            let src = source_box(&data, i, prov.part);
            assert_box_matches(&part.obb.to_params(), &src, &format!("shape {i} part {k}"));
        }
        // Every non-padding box but the zero-volume one is a part.
        let used = (0..data.box_slots)
            .filter(|&b| data.box_params(i, b).iter().any(|&v| v != 0.0))
            .count();
        let dropped = usize::from(i == 2125);
        assert_eq!(shape.parts.len() + dropped, used, "shape {i}");
    }

    // Nothing is overwritten without `overwrite`.
    let e = grass::import(&dir, &out, &opts).unwrap_err().to_string();
    assert!(e.contains("--force"), "{e}");
}

#[test]
fn cli_import_and_info_reproduce_the_source_boxes() {
    let Some(dir) = grass_dir() else { return };
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("ds");
    let bin = env!("CARGO_BIN_EXE_scores");
    let run = Command::new(bin)
        .args(["import", "grass"])
        .arg(&dir)
        .arg("-o")
        .arg(&out)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&run.stdout);
    assert!(
        run.status.success(),
        "{text}{}",
        String::from_utf8_lossy(&run.stderr)
    );
    assert!(text.contains("imported 2459 shapes, skipped 1"), "{text}");

    let data = GrassData::read(&dir).unwrap();
    for i in [3usize, 1500] {
        let file = out.join(format!("shapes/{}.json", grass::shape_id(i)));
        let info = Command::new(bin)
            .arg("info")
            .arg(&file)
            .arg("--json")
            .output()
            .unwrap();
        assert!(info.status.success());
        let v: serde_json::Value = serde_json::from_slice(&info.stdout).unwrap();
        let boxes = v["boxes"].as_array().unwrap();
        assert_eq!(boxes.len(), v["parts"].as_u64().unwrap() as usize);
        for (k, b) in boxes.iter().enumerate() {
            let stored: Vec<f64> = b
                .as_array()
                .unwrap()
                .iter()
                .map(|x| x.as_f64().unwrap())
                .collect();
            let stored: [f64; 12] = stored.try_into().unwrap();
            // No zero-volume boxes in these shapes, so part k is source slot k.
            assert_box_matches(
                &stored,
                &source_box(&data, i, k),
                &format!("info of shape {i} box {k}"),
            );
        }
    }

    // A category other than chair is refused before anything is written.
    let bad = Command::new(bin)
        .args(["import", "grass"])
        .arg(&dir)
        .arg("-o")
        .arg(tmp.path().join("tables"))
        .args(["--category", "table"])
        .output()
        .unwrap();
    assert!(!bad.status.success());
    assert!(!tmp.path().join("tables").exists());
}
