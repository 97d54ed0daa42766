//! PSB importer: a small made-up benchmark folder with broken models, and the real one.

use scores::geom::Vec3;
use scores::io::obj::read_obj;
use scores::io::{load_shape, psb, DatasetIndex, ImportOptions};
use std::collections::BTreeMap;
use std::path::Path;

/// OFF text of an axis-aligned box (8 vertices, 12 triangles) and of two boxes side by side.
fn boxes_off(boxes: &[([f64; 3], [f64; 3])]) -> String {
    let mut v = String::new();
    let mut f = String::new();
    for (b, (lo, hi)) in boxes.iter().enumerate() {
        for i in 0..8 {
            let c: Vec<f64> = (0..3)
                .map(|k| if i >> k & 1 == 1 { hi[k] } else { lo[k] })
                .collect();
            v += &format!("{} {} {}\n", c[0], c[1], c[2]);
        }
        for q in [
            [0, 1, 3, 2],
            [4, 6, 7, 5],
            [0, 4, 5, 1],
            [2, 3, 7, 6],
            [0, 2, 6, 4],
            [1, 5, 7, 3],
        ] {
            let q = q.map(|i| i + 8 * b);
            f += &format!("3 {} {} {}\n3 {} {} {}\n", q[0], q[1], q[2], q[0], q[2], q[3]);
        }
    }
    format!("OFF\n{} {} 0\n{v}{f}", boxes.len() * 8, boxes.len() * 12)
}

fn write(path: &Path, text: &str) {
    std::fs::create_dir_all(path.parent().unwrap()).unwrap();
    std::fs::write(path, text).unwrap();
}

#[test]
fn made_up_benchmark_with_broken_models() {
    let tmp = tempfile::tempdir().unwrap();
    let psb_dir = tmp.path().join("psb");
    let seat_and_leg = boxes_off(&[
        ([0.0, 0.5, 0.0], [1.0, 0.6, 1.0]),
        ([0.0, 0.0, 0.0], [0.1, 0.5, 0.1]),
    ]);
    let seg_two = "0\n".repeat(12) + &"1\n".repeat(12);
    // 101: fine. 102: segmentation too short. 103: broken mesh. 104: only segmentation 2.
    // 105: no segmentation. 7: outside the known categories. notes.off: not a model number.
    write(&psb_dir.join("off/101.off"), &seat_and_leg);
    write(&psb_dir.join("seg/101/101_0.seg"), &seg_two);
    write(&psb_dir.join("seg/101/101_1.seg"), &"0\n".repeat(24));
    write(&psb_dir.join("off/102.off"), &seat_and_leg);
    write(&psb_dir.join("seg/102/102_0.seg"), &"0\n".repeat(23));
    write(&psb_dir.join("off/103.off"), "OFF\n8 12 0\n0 0 0\n");
    write(&psb_dir.join("seg/103/103_0.seg"), &"0\n".repeat(12));
    write(&psb_dir.join("off/104.off"), &seat_and_leg);
    write(&psb_dir.join("seg/104/104_2.seg"), &seg_two);
    write(&psb_dir.join("seg/104/104_5.seg"), &"0\n".repeat(24));
    write(&psb_dir.join("off/105.off"), &seat_and_leg);
    write(&psb_dir.join("off/7.off"), &boxes_off(&[([0.0; 3], [1.0; 3])]));
    write(&psb_dir.join("seg/7/7_0.seg"), &"3\n".repeat(12));
    write(&psb_dir.join("off/notes.off"), "hello");

    let out = tmp.path().join("ds");
    let report = psb::import(&psb_dir, &out, &ImportOptions::default()).unwrap();
    let idx = DatasetIndex::load(&out).unwrap();
    assert_eq!(idx, report.index);
    assert_eq!(idx.kind, "psb");
    let ids: Vec<&str> = idx.shapes.iter().map(|e| e.id.as_str()).collect();
    assert_eq!(ids, ["101", "104", "7"]);
    let reasons: BTreeMap<String, String> = idx
        .skipped
        .iter()
        .map(|s| {
            let name = Path::new(&s.source)
                .file_name()
                .unwrap()
                .to_string_lossy()
                .into_owned();
            (name, s.reason.clone())
        })
        .collect();
    assert_eq!(reasons.len(), 4, "{reasons:?}");
    assert!(reasons["102.off"].contains("23 segment ids") && reasons["102.off"].contains("24 faces"));
    assert!(reasons["103.off"].contains("103.off") && reasons["103.off"].contains("1 of 8 vertices"));
    assert!(reasons["105.off"].contains("105"));
    assert!(reasons["notes.off"].contains("not a PSB model number"));
    assert!(
        report.notes.iter().any(|n| n.contains("104 (used 2)")),
        "{:?}",
        report.notes
    );

    let chair = load_shape(out.join("shapes/101.json")).unwrap();
    assert_eq!(chair.category.as_deref(), Some("chair"));
    assert_eq!(chair.parts.len(), 2);
    let seat = &chair.parts[0];
    assert_eq!(seat.label.as_deref(), Some("seg0"));
    assert_eq!(seat.provenance.as_ref().unwrap().shape, "101");
    assert!((seat.obb.center - Vec3::new(0.5, 0.55, 0.5)).norm() < 1e-9);
    assert!((seat.obb.lengths - Vec3::new(1.0, 0.1, 1.0)).norm() < 1e-9);
    let leg = &chair.parts[1];
    assert_eq!(leg.label.as_deref(), Some("seg1"));
    assert!((leg.obb.lengths - Vec3::new(0.1, 0.5, 0.1)).norm() < 1e-9);
    let leg_mesh = read_obj(out.join("shapes").join(leg.mesh.as_ref().unwrap())).unwrap();
    assert_eq!(leg_mesh[0].mesh.triangles.len(), 12);
    assert_eq!(leg_mesh[0].mesh.positions.len(), 8);
    let other = load_shape(out.join("shapes/7.json")).unwrap();
    assert_eq!(other.category, None);
    assert_eq!(other.parts[0].label.as_deref(), Some("seg3"));

    // Segmentation 1 labels everything 0: the two boxes still touch, so one part.
    let out1 = tmp.path().join("ds1");
    let opts = ImportOptions {
        segmentation: Some(1),
        category: Some("chair".into()),
        ..Default::default()
    };
    let r = psb::import(&psb_dir, &out1, &opts).unwrap();
    let parts: Vec<(String, usize)> = r.index.shapes.iter().map(|e| (e.id.clone(), e.parts)).collect();
    // 104 has no segmentation 1: its lowest (2) is used.
    assert_eq!(parts, [("101".to_string(), 1), ("104".to_string(), 2)]);

    // Unknown categories and existing outputs are refused.
    let bad = ImportOptions {
        category: Some("chairs".into()),
        ..Default::default()
    };
    let e = psb::import(&psb_dir, &tmp.path().join("x"), &bad)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("chairs") && e.contains("airplane, chair, table"),
        "{e}"
    );
    assert!(psb::import(&psb_dir, &out, &ImportOptions::default()).is_err());
    let again = ImportOptions {
        overwrite: true,
        ..Default::default()
    };
    assert_eq!(psb::import(&psb_dir, &out, &again).unwrap().index.shapes.len(), 3);
}

/// A few real models of each category (linked, not copied, into a temporary benchmark folder so
/// the debug-build test stays quick; the full import is timed in `benches/psb.rs`).
#[cfg(unix)]
#[test]
fn real_models_of_every_category_import_with_meshes() {
    let Some(input) = scores::shared_data_for_test("psb/off").map(|off| off.parent().unwrap().to_path_buf())
    else {
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let sample = tmp.path().join("psb");
    let models = ["61", "70", "101", "113", "150", "156"];
    for n in models {
        let off = sample.join("off");
        std::fs::create_dir_all(&off).unwrap();
        std::fs::create_dir_all(sample.join("seg")).unwrap();
        std::os::unix::fs::symlink(input.join(format!("off/{n}.off")), off.join(format!("{n}.off"))).unwrap();
        std::os::unix::fs::symlink(input.join(format!("seg/{n}")), sample.join(format!("seg/{n}"))).unwrap();
    }
    let out = tmp.path().join("ds");
    let report = psb::import(&sample, &out, &ImportOptions::default()).unwrap();
    let idx = &report.index;
    assert!(idx.skipped.is_empty(), "{:?}", idx.skipped);
    let got: Vec<(&str, &str, usize)> = idx
        .shapes
        .iter()
        .map(|e| (e.id.as_str(), e.category.as_deref().unwrap(), e.parts))
        .collect();
    // Segmentation 0 of these models has one connected piece per segment.
    assert_eq!(
        got,
        [
            ("101", "chair", 8),
            ("113", "chair", 11),
            ("150", "table", 4),
            ("156", "table", 25),
            ("61", "airplane", 6),
            ("70", "airplane", 7),
        ]
    );

    // Every part has its mesh, the meshes cover the model, and each lies in its part's box.
    for (id, faces) in [("101", 16998), ("61", 10796), ("150", 27154)] {
        let shape = load_shape(out.join(format!("shapes/{id}.json"))).unwrap();
        shape.validate().unwrap();
        let mut total = 0;
        for p in &shape.parts {
            let file = out.join("shapes").join(p.mesh.as_ref().unwrap());
            let groups = read_obj(&file).unwrap();
            total += groups[0].mesh.triangles.len();
            for v in &groups[0].mesh.positions {
                assert!(p.obb.contains(v, 1e-9), "{} outside its box", file.display());
            }
            // Tight: the box touches the mesh on every side.
            let local: Vec<Vec3> = groups[0]
                .mesh
                .positions
                .iter()
                .map(|v| p.obb.to_local(v))
                .collect();
            for k in 0..3 {
                let hi = local.iter().map(|l| l[k]).fold(f64::MIN, f64::max);
                assert!((hi - p.obb.lengths[k] / 2.0).abs() < 1e-9);
            }
        }
        assert_eq!(total, faces, "model {id}");
    }
    // Segment 5 of chair 101 has 4499 faces (counted in the .seg file).
    let chair = load_shape(out.join("shapes/101.json")).unwrap();
    let seg5 = chair
        .parts
        .iter()
        .find(|p| p.label.as_deref() == Some("seg5"))
        .unwrap();
    let m = read_obj(out.join("shapes").join(seg5.mesh.as_ref().unwrap())).unwrap();
    assert_eq!(m[0].mesh.triangles.len(), 4499);
}
