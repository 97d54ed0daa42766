//! PLY reading: labelled point clouds (ASCII, binary little- and big-endian) for
//! `scores complete --scan`, segmented meshes for `scores import ply`, our own PLY export, and
//! bad files.

use rand::SeedableRng;
use scores::apps::scan::{read_scan, sample_scan, Scan};
use scores::geom::Vec3;
use scores::io::export::{export_shape, ExportOptions};
use scores::io::ply::{read_labelled_points, read_mesh, segments};
use scores::io::{load_shape, DatasetIndex};
use scores::structure::builder::{build_hierarchy, BuildOptions};
use scores::structure::synthetic::chair;
use scores::structure::{Part, Shape};
use std::path::Path;
use std::process::Command;

fn truth() -> Shape {
    let boxes = chair(false).boxes;
    let h = build_hierarchy(&boxes, &BuildOptions::default());
    Shape::new(
        "chair",
        boxes.iter().map(|b| Part::from_obb(*b)).collect(),
        Some(h),
    )
}

/// How a point cloud is written.
#[derive(Clone, Copy)]
enum Enc {
    Ascii,
    Le,
    Be,
}

/// A PLY point cloud of `scan`: `xyz` is `float` or `double`, the label property is `label_decl`
/// (e.g. `int label`), with an ignored `float nx` between.
fn ply_points(scan: &Scan, enc: Enc, xyz: &str, label_decl: &str) -> Vec<u8> {
    let format = match enc {
        Enc::Ascii => "ascii",
        Enc::Le => "binary_little_endian",
        Enc::Be => "binary_big_endian",
    };
    let mut out = format!(
        "ply\nformat {format} 1.0\ncomment made by a test\nelement vertex {}\nproperty {xyz} x\n\
property {xyz} y\nproperty {xyz} z\nproperty float nx\nproperty {label_decl}\nend_header\n",
        scan.points.len()
    )
    .into_bytes();
    let label_ty = label_decl.split_whitespace().next().unwrap();
    for (p, &l) in scan.points.iter().zip(&scan.labels) {
        match enc {
            Enc::Ascii => out.extend(format!("{} {} {} 0.5 {l}\n", p.x, p.y, p.z).bytes()),
            Enc::Le | Enc::Be => {
                let le = matches!(enc, Enc::Le);
                let mut put = |b: &[u8]| {
                    let mut b = b.to_vec();
                    if !le {
                        b.reverse();
                    }
                    out.extend(b);
                };
                for c in [p.x, p.y, p.z] {
                    if xyz == "double" {
                        put(&c.to_le_bytes());
                    } else {
                        put(&(c as f32).to_le_bytes());
                    }
                }
                put(&0.5f32.to_le_bytes());
                match label_ty {
                    "uchar" => put(&[l as u8]),
                    "ushort" => put(&(l as u16).to_le_bytes()),
                    "int" => put(&(l as i32).to_le_bytes()),
                    "float" => put(&(l as f32).to_le_bytes()),
                    other => panic!("{other}"),
                }
            }
        }
    }
    out
}

#[test]
fn labelled_point_clouds_read_in_every_encoding() {
    let t = truth();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
    let scan = sample_scan(&t, &[], 300.0, 0.002, &mut rng);
    assert!(scan.points.len() > 100);
    let labels: std::collections::BTreeSet<_> = scan.labels.iter().collect();
    assert!(labels.len() >= 5);
    let tmp = tempfile::tempdir().unwrap();
    for (k, (enc, xyz, decl)) in [
        (Enc::Ascii, "float", "int label"),
        (Enc::Le, "double", "ushort segment"),
        (Enc::Be, "float", "uchar class"),
        (Enc::Le, "float", "float scalar_label"),
        (Enc::Be, "double", "int part"),
    ]
    .into_iter()
    .enumerate()
    {
        let path = tmp.path().join(format!("scan{k}.ply"));
        std::fs::write(&path, ply_points(&scan, enc, xyz, decl)).unwrap();
        let (points, got_labels) = read_labelled_points(&path).unwrap();
        assert_eq!(got_labels, scan.labels, "{decl}");
        assert_eq!(points.len(), scan.points.len());
        let tol = if xyz == "double" { 0.0 } else { 1e-6 };
        for (a, b) in points.iter().zip(&scan.points) {
            assert!((a - b).norm() <= tol, "{decl}: {a} vs {b}");
        }
        // read_scan picks the PLY reader by extension.
        let s = read_scan(&path).unwrap();
        assert_eq!(s.labels, scan.labels);
    }
}

#[test]
fn complete_reads_a_ply_scan() {
    let model = Path::new(env!("CARGO_MANIFEST_DIR")).join("models/chair");
    let t = truth();
    let placed = t.placed_boxes();
    let lowest = (0..placed.len())
        .min_by(|&a, &b| placed[a].obb.center.y.total_cmp(&placed[b].obb.center.y))
        .unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
    let scan = sample_scan(&t, &[lowest], 600.0, 0.002, &mut rng);
    let tmp = tempfile::tempdir().unwrap();
    std::fs::write(
        tmp.path().join("scan.ply"),
        ply_points(&scan, Enc::Le, "float", "int label"),
    )
    .unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_scores"))
        .args([
            "complete",
            "--scan",
            "scan.ply",
            "--model",
            model.to_str().unwrap(),
            "-o",
            "out",
        ])
        .current_dir(tmp.path())
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(tmp.path().join("out/report.json")).unwrap()).unwrap();
    assert_eq!(report["input_parts"].as_u64().unwrap() as usize, placed.len() - 1);
    assert_eq!(
        report["output_parts"].as_u64().unwrap() as usize,
        placed.len(),
        "{report}"
    );
}

const LABELLED_MESH: &str = "ply\nformat ascii 1.0\nelement vertex 8\nproperty float x\nproperty float y\n\
property float z\nproperty int label\nelement face 4\nproperty list uchar int vertex_indices\n\
property uchar segment\nend_header\n\
0 0 0 1\n1 0 0 1\n0 1 0 1\n0 0 1 1\n5 0 0 2\n6 0 0 2\n5 1 0 2\n5 0 2 2\n\
3 0 2 1 3\n4 0 1 3 2 3\n3 4 6 5 9\n4 4 5 7 6 9\n";

#[test]
fn labelled_meshes_import_one_part_per_label() {
    let tmp = tempfile::tempdir().unwrap();
    let file = tmp.path().join("two.ply");
    std::fs::write(&file, LABELLED_MESH).unwrap();
    let m = read_mesh(&file).unwrap();
    assert_eq!(m.triangles.len(), 6, "the quads are fanned");
    // Face labels win over vertex labels.
    assert_eq!(m.face_labels, Some(vec![3, 3, 3, 9, 9, 9]));
    let segs = segments(&m);
    assert_eq!(
        segs.iter().map(|(n, _)| n.as_str()).collect::<Vec<_>>(),
        ["label3", "label9"]
    );
    assert_eq!(segs[1].1.positions.len(), 4);
    let ds = tmp.path().join("ds");
    let o = Command::new(env!("CARGO_BIN_EXE_scores"))
        .args(["import", "ply"])
        .arg(&file)
        .arg("-o")
        .arg(&ds)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let idx = DatasetIndex::load(&ds).unwrap();
    let shape = load_shape(ds.join(&idx.shapes[0].file)).unwrap();
    assert_eq!(shape.parts.len(), 2);
    let (lo, hi) = shape.parts[1].obb.aabb();
    assert!(
        (lo - Vec3::new(5.0, 0.0, 0.0)).norm() < 1e-6 && (hi - Vec3::new(6.0, 1.0, 2.0)).norm() < 1e-6,
        "{lo} {hi}"
    );
    assert!(ds.join("shapes/two/part_1.obj").exists());
}

#[test]
fn our_ply_export_reads_back_one_part_per_colour() {
    let t = truth();
    let tmp = tempfile::tempdir().unwrap();
    for ascii in [false, true] {
        let out = tmp.path().join(format!("chair{ascii}.ply"));
        // Distinct colours: one part per placed box. Default colours (all grey): one part.
        let colors: Vec<[u8; 3]> = (0..t.parts.len())
            .map(|k| [(k * 20 % 250) as u8, 100, 200])
            .collect();
        let opts = ExportOptions {
            colors,
            ply_ascii: ascii,
            ..Default::default()
        };
        export_shape(&t, None, &out, &opts).unwrap();
        let m = read_mesh(&out).unwrap();
        assert_eq!(m.positions.len(), 8 * t.placed_boxes().len());
        assert!(m.vertex_labels.is_none() && m.face_labels.is_none());
        let segs = segments(&m);
        assert_eq!(
            segs.len(),
            t.parts.len(),
            "symmetry copies share their part's colour"
        );
        assert!(segs.iter().all(|(n, _)| n.starts_with("rgb")));
        let grey = tmp.path().join(format!("grey{ascii}.ply"));
        let opts = ExportOptions {
            ply_ascii: ascii,
            ..Default::default()
        };
        export_shape(&t, None, &grey, &opts).unwrap();
        assert_eq!(segments(&read_mesh(&grey).unwrap()).len(), 1);
    }
}

#[test]
fn bad_ply_files_are_errors_naming_the_file() {
    let tmp = tempfile::tempdir().unwrap();
    let scan = Scan {
        points: vec![Vec3::new(0.0, 0.0, 0.0), Vec3::new(1.0, 2.0, 3.0)],
        labels: vec![1, 2],
    };
    let good = ply_points(&scan, Enc::Le, "float", "int label");
    let cases: Vec<(&str, Vec<u8>, &str)> = vec![
        ("truncated", good[..good.len() - 3].to_vec(), "vertex"),
        ("header", b"ply\nformat ascii 1.0\nelement vertex 1\nproperty floot x\nend_header\n".to_vec(), "header"),
        ("nolabel", b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\nend_header\n0 0 0\n".to_vec(), "label"),
        ("huge", b"ply\nformat binary_little_endian 1.0\nelement vertex 4000000000\nproperty float x\nproperty float y\nproperty float z\nproperty int label\nend_header\n".to_vec(), "limits"),
        ("index", b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nproperty int label\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0 1\n1 0 0 1\n0 1 0 1\n3 0 1 5\n".to_vec(), "out of range"),
        ("nan", {
            let nan = Scan { points: vec![Vec3::new(f64::NAN, 0.0, 0.0)], labels: vec![1] };
            ply_points(&nan, Enc::Le, "float", "int label")
        }, "finite"),
    ];
    for (name, bytes, want) in cases {
        let path = tmp.path().join(format!("{name}.ply"));
        std::fs::write(&path, &bytes).unwrap();
        let e = read_labelled_points(&path).unwrap_err().to_string();
        assert!(
            e.contains(&format!("{name}.ply")) && e.contains(want),
            "{name}: {e}"
        );
    }
    let path = tmp.path().join("negative.ply");
    std::fs::write(
        &path,
        "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\nproperty int label\nend_header\n0 0 0 -1\n",
    )
    .unwrap();
    let e = read_labelled_points(&path).unwrap_err().to_string();
    assert!(e.contains("negative.ply") && e.contains("-1"), "{e}");
    // Every truncation of a binary file is an error, never a panic.
    for cut in 0..good.len() {
        assert!(
            scores::io::ply::parse_ply(&good[..cut], Path::new("t.ply")).is_err(),
            "cut at {cut}"
        );
    }
}
