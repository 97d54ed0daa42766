//! Part retrieval and docking (src/transfer): known gaps close, symmetric copies stay
//! symmetric, the obviously best database part is found, bad databases are clear errors.

use scores::geom::contact::box_distance;
use scores::geom::{Mesh, Obb, Symmetry, Vec3};
use scores::io::dataset::{DatasetWriter, Split};
use scores::io::export::{box_mesh, load_part_mesh};
use scores::io::obj::write_obj;
use scores::structure::{Hierarchy, Node, Part, Provenance, Shape};
use scores::transfer::retrieval::{
    context_codes, describe_shape, ContextCode, DatabaseOptions, DescriptorWeights,
};
use scores::transfer::{
    dock, retrieve_meshes, DockingOptions, PartDatabase, RetrievalOptions, SourceGeometry,
};
use std::path::Path;

fn aabox(lo: [f64; 3], hi: [f64; 3]) -> Obb {
    let lo = Vec3::from(lo);
    let hi = Vec3::from(hi);
    Obb::axis_aligned((lo + hi) * 0.5, hi - lo)
}

fn sourced(obb: Obb, k: usize) -> Part {
    let mut p = Part::from_obb(obb);
    p.provenance = Some(Provenance {
        shape: "src".into(),
        part: k,
    });
    p
}

/// A plank on top of a block, `gap` (share of the shape diagonal) apart.
fn stacked(gap_share: f64) -> Shape {
    let bottom = aabox([0.0, 0.0, 0.0], [1.0, 1.0, 1.0]);
    // Diagonal of the union is ~sqrt(1 + 1.1^2 + 1) for small gaps; solve for the gap.
    let mut g = gap_share * 1.8;
    for _ in 0..20 {
        let d = (2.0 + (1.1 + g).powi(2)).sqrt();
        g = gap_share * d;
    }
    let top = aabox([0.0, 1.0 + g, 0.0], [1.0, 1.1 + g, 1.0]);
    Shape::new("s", vec![sourced(bottom, 0), sourced(top, 1)], None)
}

#[test]
fn docking_closes_a_gap_within_the_contact_tolerance() {
    // 1.5% of the diagonal: within the 2% the project counts as contact.
    let mut shape = stacked(0.015);
    let diag = shape.diagonal();
    let before = box_distance(&shape.parts[0].obb, &shape.parts[1].obb);
    assert!((before / diag - 0.015).abs() < 1e-6, "{}", before / diag);
    let mut meshes = vec![None, None];
    let report = dock(&mut shape, &mut meshes, &DockingOptions::default(), &|_, _| true);
    assert_eq!(report.pairs.len(), 1);
    assert!((report.gap_before_max_pct - 1.5).abs() < 1e-4, "{report:?}");
    assert!(report.gap_after_max_pct < 0.015, "{report:?}");
    let after = box_distance(&shape.parts[0].obb, &shape.parts[1].obb);
    assert!(after / diag < 2e-4, "boxes still {} apart", after / diag);
    // Both parts moved toward each other, neither jumped: the move is about the gap.
    assert!(report.max_translation_pct < 1.5, "{report:?}");
    assert_eq!(report.moved_parts, 2);
}

#[test]
fn docking_closes_gaps_between_meshes_and_moves_the_meshes() {
    let mut shape = stacked(0.0);
    // The meshes fill their boxes but the top one is 1.5% of the diagonal short at the
    // bottom face: boxes touch, meshes do not.
    let diag = shape.diagonal();
    let top = shape.parts[1].obb;
    let short = Obb::axis_aligned(
        top.center + Vec3::new(0.0, 0.0075 * diag, 0.0),
        top.lengths - Vec3::new(0.0, 0.015 * diag, 0.0),
    );
    let mut meshes = vec![Some(box_mesh(&shape.parts[0].obb)), Some(box_mesh(&short))];
    let report = dock(&mut shape, &mut meshes, &DockingOptions::default(), &|_, _| true);
    assert_eq!(report.pairs.len(), 1);
    assert!((report.gap_before_max_pct - 1.5).abs() < 1e-3, "{report:?}");
    assert!(report.gap_after_max_pct < 0.05, "{report:?}");
    let (lo_top, _) = meshes[1].as_ref().unwrap().bounds().unwrap();
    let (_, hi_bottom) = meshes[0].as_ref().unwrap().bounds().unwrap();
    assert!(
        (lo_top.y - hi_bottom.y).abs() < 5e-4 * diag,
        "{lo_top} {hi_bottom}"
    );
}

#[test]
fn docking_respects_the_pair_filter_and_far_parts() {
    let mut shape = stacked(0.015);
    let orig = shape.clone();
    let mut meshes = vec![None, None];
    let report = dock(&mut shape, &mut meshes, &DockingOptions::default(), &|_, _| false);
    assert!(report.pairs.is_empty());
    assert_eq!(shape, orig);
    // 10% apart is not an adjacency (tolerance 2%): nothing moves.
    let mut far = stacked(0.10);
    let orig = far.clone();
    let report = dock(&mut far, &mut meshes, &DockingOptions::default(), &|_, _| true);
    assert!(report.pairs.is_empty());
    assert_eq!(far, orig);
}

/// A seat and two legs mirrored about x = 0; the legs end `gaps` below the seat. With
/// `stretcher`, a bar left of the left leg, 0.05 away, breaks the mirror symmetry.
fn seat_and_legs(gaps: [f64; 2], symmetric: bool, stretcher: bool) -> Shape {
    let seat = aabox([-1.0, 1.0, -0.5], [1.0, 1.1, 0.5]);
    let left = aabox([-0.9, 0.0, -0.1], [-0.7, 1.0 - gaps[0], 0.1]);
    let right = aabox([0.7, 0.0, -0.1], [0.9, 1.0 - gaps[1], 0.1]);
    let mut parts = vec![sourced(seat, 0), sourced(left, 1), sourced(right, 2)];
    let mut root = Node::Adj { left: 0, right: 2 };
    if stretcher {
        parts.push(sourced(aabox([-1.3, 0.4, -0.05], [-0.95, 0.5, 0.05]), 3));
        root = Node::Adj { left: 3, right: 4 };
    }
    let hierarchy = symmetric.then(|| Hierarchy {
        nodes: vec![
            Node::Leaf { part: 0 },
            Node::Leaf { part: 1 },
            Node::Sym {
                child: 1,
                symmetry: Symmetry::Reflect {
                    normal: Vec3::x(),
                    point: Vec3::zeros(),
                },
                copies: vec![2],
            },
            Node::Adj { left: 0, right: 2 },
        ]
        .into_iter()
        .chain(stretcher.then_some(Node::Leaf { part: 3 }))
        .chain(stretcher.then_some(root))
        .collect(),
        root: if stretcher { 5 } else { 3 },
    });
    let s = Shape::new("legs", parts, hierarchy);
    s.validate().unwrap();
    s
}

fn mirror_error(shape: &Shape) -> f64 {
    let l = shape.parts[1].obb;
    let r = shape.parts[2].obb;
    let mirrored = Vec3::new(-l.center.x, l.center.y, l.center.z);
    (mirrored - r.center).norm() + (l.lengths - r.lengths).norm()
}

#[test]
fn symmetric_legs_stay_symmetric_while_docking() {
    let mut meshes = vec![None, None, None];
    // Both legs short: a symmetric problem stays symmetric, and both gaps close.
    let mut even = seat_and_legs([0.035, 0.035], true, false);
    let r = dock(&mut even, &mut meshes, &DockingOptions::default(), &|_, _| true);
    assert_eq!(r.pairs.len(), 2, "{r:?}");
    assert!(r.gap_after_max_pct < 0.05, "{r:?}");
    assert!(mirror_error(&even) < 1e-6, "{}", mirror_error(&even));
    // A stretcher pulls the left leg sideways: alone it moves and its mirror image does not;
    // in a reflection group the right leg moves the mirrored way.
    let mut meshes = vec![None, None, None, None];
    let mut free = seat_and_legs([0.035, 0.035], false, true);
    let r = dock(&mut free, &mut meshes, &DockingOptions::default(), &|_, _| true);
    assert_eq!(r.pairs.len(), 3, "{r:?}");
    assert!(mirror_error(&free) > 0.01, "{}", mirror_error(&free));
    let mut grouped = seat_and_legs([0.035, 0.035], true, true);
    let r = dock(&mut grouped, &mut meshes, &DockingOptions::default(), &|_, _| {
        true
    });
    assert!(mirror_error(&grouped) < 1e-3, "{}", mirror_error(&grouped));
    assert!(r.gap_after_max_pct < 0.25 * r.gap_before_max_pct, "{r:?}");
}

/// Writes `mesh` and returns its file name relative to `dir`.
fn write_mesh(dir: &Path, name: &str, mesh: &Mesh) -> String {
    write_obj(dir.join(name), mesh).unwrap();
    name.to_string()
}

/// A chair-like database shape: seat, a vertical leg, a back panel, each with a mesh.
fn db_chair(dir: &Path, id: &str, shift: f64) -> Shape {
    let seat = aabox([0.0, 0.5, 0.0], [1.0, 0.6, 1.0]);
    let leg = aabox([0.05 + shift, 0.0, 0.05], [0.15 + shift, 0.5, 0.15]);
    let back = aabox([0.0, 0.6, 0.9], [1.0, 1.4, 1.0]);
    let parts = [seat, leg, back]
        .iter()
        .enumerate()
        .map(|(k, b)| {
            let mut p = Part::from_obb(*b);
            p.mesh = Some(write_mesh(dir, &format!("{id}/part_{k}.obj"), &box_mesh(b)));
            p
        })
        .collect();
    let mut s = Shape::new(id, parts, None);
    s.category = Some("chair".into());
    s
}

#[test]
fn retrieval_picks_the_obvious_part_and_fits_it_to_the_box() {
    let dir = tempfile::tempdir().unwrap();
    let db_dir = dir.path().join("db");
    std::fs::create_dir_all(&db_dir).unwrap();
    let a = db_chair(&db_dir, "a", 0.0);
    let b = db_chair(&db_dir, "b", 0.4);
    let db = PartDatabase::from_shapes(
        &[
            SourceGeometry {
                shape: &a,
                folder: Some(&db_dir),
                rotation: nalgebra::Matrix3::identity(),
            },
            SourceGeometry {
                shape: &b,
                folder: Some(&db_dir),
                rotation: nalgebra::Matrix3::identity(),
            },
        ],
        "hand-built",
        None,
        &DatabaseOptions::default(),
    )
    .unwrap();
    assert_eq!((db.len(), db.without_mesh), (6, 0));
    // The composed chair: seat and back from a source, a synthesised leg at a's leg position,
    // scaled by 2 and moved (descriptors are relative to the shape).
    let t = Vec3::new(3.0, 1.0, -2.0);
    let scale = |o: &Obb| Obb {
        center: o.center * 2.0 + t,
        lengths: o.lengths * 2.0,
        axes: o.axes,
    };
    let leg_box = scale(&a.parts[1].obb);
    let mut composed = Shape::new(
        "c",
        vec![
            sourced(scale(&a.parts[0].obb), 0),
            Part::from_obb(leg_box),
            sourced(scale(&a.parts[2].obb), 2),
        ],
        None,
    );
    let descs = describe_shape(&composed, None);
    let hits = db.query(&descs[1], Some("chair"), 3, &DescriptorWeights::default());
    assert_eq!(hits.len(), 3);
    let best = &db.parts[hits[0].0];
    assert_eq!((best.shape.as_str(), best.part), ("a", 1), "{hits:?}");
    assert!(hits[0].1 < 1e-9, "{hits:?}");
    // The same leg of b, moved sideways, is second; seats and backs are far.
    assert_eq!(
        (db.parts[hits[1].0].shape.as_str(), db.parts[hits[1].0].part),
        ("b", 1)
    );
    assert!(hits[1].1 > 0.01 && hits[2].1 > hits[1].1, "{hits:?}");

    let out = dir.path().join("out");
    let report = retrieve_meshes(&mut composed, &db, None, &RetrievalOptions::default(), &out).unwrap();
    assert_eq!(report.retrieved.len(), 1);
    assert!(report.boxes_only.is_empty());
    let r = &report.retrieved[0];
    assert_eq!((r.index, r.db_shape.as_str(), r.db_part), (1, "a", 1));
    // Only the synthesised part was touched, and its mesh fills its box.
    assert!(composed.parts[0].mesh.is_none() && composed.parts[2].mesh.is_none());
    let mesh = load_part_mesh(&out.join(composed.parts[1].mesh.as_ref().unwrap())).unwrap();
    let (lo, hi) = mesh.bounds().unwrap();
    let (blo, bhi) = leg_box.aabb();
    assert!((lo - blo).norm() < 1e-9 && (hi - bhi).norm() < 1e-9, "{lo} {hi}");
}

#[test]
fn retrieval_without_meshes_leaves_boxes_and_says_why() {
    let dir = tempfile::tempdir().unwrap();
    let src = Shape::new("g", vec![Part::from_obb(aabox([0.0; 3], [1.0; 3]))], None);
    let db = PartDatabase::from_shapes(
        &[SourceGeometry {
            shape: &src,
            folder: None,
            rotation: nalgebra::Matrix3::identity(),
        }],
        "sources",
        None,
        &DatabaseOptions::default(),
    )
    .unwrap();
    assert_eq!((db.len(), db.without_mesh), (0, 1));
    let mut composed = Shape::new("c", vec![Part::from_obb(aabox([0.0; 3], [1.0, 0.1, 1.0]))], None);
    let r = retrieve_meshes(&mut composed, &db, None, &RetrievalOptions::default(), dir.path()).unwrap();
    assert!(r.retrieved.is_empty());
    assert_eq!(r.boxes_only.len(), 1);
    assert!(
        r.boxes_only[0].reason.contains("no part"),
        "{}",
        r.boxes_only[0].reason
    );
    assert!(composed.parts[0].mesh.is_none());
}

#[test]
fn database_loads_from_a_dataset_folder() {
    let dir = tempfile::tempdir().unwrap();
    let ds = dir.path().join("ds");
    let mut w = DatasetWriter::create(&ds, "test", "hand-built", "all train", false).unwrap();
    let side = w.side_dir("a");
    let mut a = db_chair(&side, "x", 0.0);
    // Mesh paths are relative to the shape file's folder (`shapes/`).
    for p in &mut a.parts {
        p.mesh = p.mesh.as_ref().map(|m| format!("a/{m}"));
    }
    a.id = "a".into();
    a.parts[2].mesh = None;
    w.add(&a, Split::Train).unwrap();
    w.finish().unwrap();
    let db = PartDatabase::load(&ds, None, &DatabaseOptions::default()).unwrap();
    assert_eq!((db.shapes, db.len(), db.without_mesh), (1, 2, 1));
    assert!(db.parts.iter().all(|p| p.mesh.is_file()));
}

#[test]
fn bad_database_folders_are_clear_errors() {
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("nope");
    let e = PartDatabase::load(&missing, None, &DatabaseOptions::default())
        .unwrap_err()
        .to_string();
    assert!(e.contains("nope") && e.contains("not a folder"), "{e}");
    let empty = dir.path().join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    let e = PartDatabase::load(&empty, None, &DatabaseOptions::default())
        .unwrap_err()
        .to_string();
    assert!(e.contains("index.json"), "{e}");
    std::fs::write(
        empty.join("index.json"),
        "{\"format\": \"scores-dataset\", \"vers",
    )
    .unwrap();
    let e = PartDatabase::load(&empty, None, &DatabaseOptions::default())
        .unwrap_err()
        .to_string();
    assert!(e.contains("index.json"), "{e}");
}

#[test]
fn context_codes_are_unit_vectors_for_every_part() {
    let model_dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("models/chair");
    if !model_dir.join("config.json").exists() {
        eprintln!("skipping: no model at {}", model_dir.display());
        return;
    }
    let model = scores::model::Model::load(&model_dir).unwrap();
    let shape = seat_and_legs([0.0, 0.0], true, false);
    let no_h = Shape::new("flat", shape.parts.clone(), None);
    let codes = context_codes(&model, &[&shape, &no_h], ContextCode::Outer, Some(1.5));
    assert_eq!(codes.len(), 2);
    for c in &codes[0] {
        let c = c.as_ref().expect("every part has a code");
        let n: f32 = c.iter().map(|x| x * x).sum::<f32>().sqrt();
        assert!((n - 1.0).abs() < 1e-4);
    }
    // The mirrored copy shares its generator's leaf, so its code.
    assert_eq!(codes[0][1], codes[0][2]);
    assert_ne!(codes[0][0], codes[0][1]);
    assert!(codes[1].iter().all(Option::is_none));
    let inner = context_codes(&model, &[&shape], ContextCode::Inner, None);
    assert_ne!(inner[0][0], codes[0][0]);
    assert!(context_codes(&model, &[&shape], ContextCode::None, None)[0]
        .iter()
        .all(Option::is_none));
}
