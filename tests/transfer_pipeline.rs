//! `scores compose` with part retrieval and docking end to end, on a hand-built chair with part
//! meshes (needs the default model at models/chair; skipped without it).

use scores::compose::optimize::ComposeOptions;
use scores::geom::Obb;
use scores::io::dataset::{DatasetWriter, Split};
use scores::io::export::{box_mesh, load_part_mesh};
use scores::io::obj::write_obj;
use scores::io::{load_shape, save_shape};
use scores::jobs::compose::SourceSpec;
use scores::jobs::compose::{run, ComposeJob};
use scores::structure::synthetic::chair;
use scores::structure::{Part, Shape};
use std::path::{Path, PathBuf};

/// The synthetic chair with each part's mesh a box 90% of its box's size (so meshes of
/// touching boxes have small gaps), written as `dir/<id>.json` + `dir/<id>/part_<k>.obj`.
fn chair_with_meshes(dir: &Path, id: &str) -> Shape {
    let parts = chair(true)
        .boxes
        .iter()
        .enumerate()
        .map(|(k, b)| {
            let inner = Obb {
                lengths: b.lengths * 0.9,
                ..*b
            };
            let name = format!("{id}/part_{k}.obj");
            write_obj(dir.join(&name), &box_mesh(&inner)).unwrap();
            let mut p = Part::from_obb(*b);
            p.mesh = Some(name);
            p
        })
        .collect();
    let mut s = Shape::new(id, parts, None);
    s.category = Some("chair".into());
    s
}

fn job(
    dir: &Path,
    sources: Vec<SourceSpec>,
    parts_db: Option<PathBuf>,
    docking: bool,
    eta: f64,
) -> ComposeJob {
    ComposeJob {
        model_dir: Path::new(env!("CARGO_MANIFEST_DIR")).join("models/chair"),
        sources,
        offsets: vec![],
        options: ComposeOptions {
            iterations: 4,
            eta_threshold: eta,
            ..Default::default()
        },
        out_dir: dir.to_path_buf(),
        overwrite: true,
        any_category: false,
        scale_to: None,
        parts_db,
        docking,
        rotations: vec![],
        auto_orient: false,
        pictures: true,
        extra_files: vec![],
    }
}

#[test]
fn compose_fills_synthesized_boxes_and_docks_parts() {
    let model = Path::new(env!("CARGO_MANIFEST_DIR")).join("models/chair/config.json");
    if !model.exists() {
        eprintln!("skipping: no model at {}", model.display());
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let src_dir = tmp.path().join("src");
    let a = chair_with_meshes(&src_dir, "a");
    save_shape(&a, src_dir.join("a.json")).unwrap();
    // The database: another copy of the chair in a dataset folder.
    let db_dir = tmp.path().join("db");
    let mut w = DatasetWriter::create(&db_dir, "test", "hand-built", "all train", false).unwrap();
    let mut d = chair_with_meshes(&db_dir.join("shapes"), "d");
    d.id = "d".into();
    w.add(&d, Split::Train).unwrap();
    w.finish().unwrap();
    // Seat, back and arms only: the legs are missing.
    let sources = vec![SourceSpec {
        path: src_dir.join("a.json"),
        parts: Some(vec![0, 1, 6, 7]),
    }];
    let out = tmp.path().join("out");
    let (_, report) = run(&job(&out, sources.clone(), Some(db_dir.clone()), true, 0.3)).unwrap();
    let composed = load_shape(out.join("composed.json")).unwrap();
    // Every synthesised part is accounted for: filled from the database or left a box.
    let added: Vec<usize> = report.added.iter().map(|p| p.index).collect();
    let retrieval = report.retrieval.as_ref();
    if !added.is_empty() {
        let r = retrieval.expect("synthesised parts mean a retrieval report");
        let mut seen: Vec<usize> = r
            .retrieved
            .iter()
            .map(|p| p.index)
            .chain(r.boxes_only.iter().map(|p| p.index))
            .collect();
        seen.sort();
        assert_eq!(seen, added);
        // The database has meshes for everything, so nothing stays a box.
        assert!(r.boxes_only.is_empty(), "{r:?}");
        for p in &r.retrieved {
            assert_eq!(p.db_shape, "d");
            let mesh = composed.parts[p.index].mesh.as_ref().expect("mesh written");
            assert!(load_part_mesh(&out.join(mesh)).unwrap().triangles.len() == 12);
        }
    }
    // Docking ran and opened no gaps; every part has a mesh and the report says so.
    let dk = report.docking.as_ref().expect("docking on");
    assert!(dk.gap_after_max_pct <= dk.gap_before_max_pct + 0.05, "{dk:?}");
    assert!(composed.parts.iter().all(|p| p.mesh.is_some()));
    assert_eq!(report.meshes.transferred, composed.parts.len());
    let text = std::fs::read_to_string(out.join("report.json")).unwrap();
    assert!(text.contains("\"docking\"") && text.contains("gap_after_max_pct"));

    // The whole chair, composed exactly (eta 1: nothing added or removed): the meshes 10%
    // short of their boxes leave gaps at the contacts, and docking closes them.
    let whole = vec![SourceSpec {
        path: src_dir.join("a.json"),
        parts: None,
    }];
    let out3 = tmp.path().join("out3");
    let (_, r3) = run(&job(&out3, whole, None, true, 1.0)).unwrap();
    assert!(r3.retrieval.is_none() && r3.added.is_empty());
    let dk = r3.docking.as_ref().expect("docking on");
    assert!(!dk.pairs.is_empty());
    assert!(dk.gap_before_max_pct > 0.5, "{dk:?}");
    assert!(dk.gap_after_max_pct < 0.5 * dk.gap_before_max_pct, "{dk:?}");
    assert!(dk.gap_after_mean_pct < dk.gap_before_mean_pct, "{dk:?}");

    // --no-docking: no docking report, the boxes stay where composition put them.
    let out2 = tmp.path().join("out2");
    let (c2, r2) = run(&job(&out2, sources, Some(db_dir), false, 0.3)).unwrap();
    assert!(r2.docking.is_none());
    let undocked = load_shape(out2.join("composed.json")).unwrap();
    assert_eq!(undocked.boxes(), c2.shape.boxes());
}

/// The synthetic chair turned by `degrees` about the up axis, meshes included.
fn turned_chair_with_meshes(dir: &Path, id: &str, degrees: f64) -> Shape {
    let r =
        *nalgebra::Rotation3::from_axis_angle(&nalgebra::Vector3::y_axis(), degrees.to_radians()).matrix();
    let mut s = chair_with_meshes(dir, id);
    for (k, p) in s.parts.iter_mut().enumerate() {
        p.obb = p.obb.transformed(&r, &nalgebra::Vector3::zeros());
        let file = dir.join(format!("{id}/part_{k}.obj"));
        let mut m4 = nalgebra::Matrix4::identity();
        m4.fixed_view_mut::<3, 3>(0, 0).copy_from(&r);
        let mesh = load_part_mesh(&file).unwrap().transformed(&m4);
        write_obj(&file, &mesh).unwrap();
    }
    s
}

#[test]
fn auto_orientation_turns_sources_the_same_way_and_meshes_turn_with_them() {
    let model = Path::new(env!("CARGO_MANIFEST_DIR")).join("models/chair/config.json");
    if !model.exists() {
        eprintln!("skipping: no model at {}", model.display());
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let src_dir = tmp.path().join("src");
    let mut degrees = Vec::new();
    for (id, turn) in [("plain", 0.0), ("turned", 90.0)] {
        let s = turned_chair_with_meshes(&src_dir, id, turn);
        save_shape(&s, src_dir.join(format!("{id}.json"))).unwrap();
        let sources = vec![SourceSpec {
            path: src_dir.join(format!("{id}.json")),
            parts: None,
        }];
        let out = tmp.path().join(format!("out-{id}"));
        let mut j = job(&out, sources, None, false, 1.0);
        j.auto_orient = true;
        let (_, report) = run(&j).unwrap();
        degrees.push(report.orientation_degrees[0]);
        // Every mesh lies in its composed box (whether it turned rather than being relabelled is
        // checked by `transfer::tests::a_turned_source_turns_its_meshes`: box-shaped meshes
        // cannot tell).
        let composed = load_shape(out.join("composed.json")).unwrap();
        for p in &composed.parts {
            let mesh = load_part_mesh(&out.join(p.mesh.as_ref().unwrap())).unwrap();
            let tol = 0.05 * p.obb.diagonal();
            assert!(
                mesh.positions.iter().all(|v| p.obb.contains(v, tol)),
                "{id}: {:?}",
                p.obb
            );
        }
    }
    // Both chairs end up facing the same way: the turned one is turned 90 degrees less.
    assert_eq!((degrees[1] + 90.0) % 360.0, degrees[0] % 360.0, "{degrees:?}");
}
