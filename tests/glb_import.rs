//! glTF reading: our exports rebuild the shape exactly (GRASS chairs, PSB meshes), other files
//! become one part per mesh node with world transforms applied, bad files are errors.

use gltf_json as json;
use json::validation::{Checked::Valid, USize64};
use scores::io::export::{export_shape, placed_parts, to_glb, ExportOptions};
use scores::io::glb::{parse_gltf, read_gltf};
use scores::io::grass::{self, GrassData};
use scores::io::obj::read_obj;
use scores::io::{load_shape, psb, DatasetIndex, ImportOptions};
use scores::structure::Shape;
use std::collections::BTreeMap;
use std::path::Path;
use std::process::Command;

fn assert_same_shape(got: &Shape, want: &Shape) {
    assert_eq!(got.id, want.id);
    assert_eq!(got.category, want.category);
    assert_eq!(got.hierarchy, want.hierarchy, "{}: hierarchy", want.id);
    assert_eq!(got.parts.len(), want.parts.len());
    for (k, (a, b)) in got.parts.iter().zip(&want.parts).enumerate() {
        let d = a.obb.max_param_diff(&b.obb);
        assert!(d <= 1e-6, "{} part {k}: box differs by {d}", want.id);
        assert_eq!(a.label, b.label);
        assert_eq!(a.provenance, b.provenance);
        assert_eq!(a.mesh, b.mesh);
    }
}

#[test]
fn grass_chairs_round_trip_exactly() {
    let Some(op) = scores::shared_data_for_test(&format!("grass-chairs/{}", grass::OP_FILE)) else {
        return;
    };
    let data = GrassData::read(op.parent().unwrap()).unwrap();
    let mut syms = 0;
    for i in 0..80 {
        let shape = data.decode(i).unwrap().shape;
        let parts = placed_parts(&shape, None, false).unwrap();
        let bytes = to_glb(&shape, &parts, &[]).unwrap();
        let back = parse_gltf(&bytes, Path::new("x.glb"), "other").unwrap();
        assert!(back.exact);
        assert!(back.meshes.iter().all(Option::is_none), "boxes carry no meshes");
        assert_same_shape(&back.shape, &shape);
        syms += shape.hierarchy.as_ref().unwrap().type_counts().2;
    }
    assert!(syms > 50, "the sample has symmetry groups ({syms})");
}

#[test]
fn psb_meshes_round_trip_with_vertex_counts() {
    let Some(off) = scores::shared_data_for_test("psb/off") else {
        return;
    };
    let input = off.parent().unwrap();
    let tmp = tempfile::tempdir().unwrap();
    let sample = tmp.path().join("psb");
    for n in ["101", "156"] {
        std::fs::create_dir_all(sample.join("off")).unwrap();
        std::fs::create_dir_all(sample.join("seg")).unwrap();
        std::os::unix::fs::symlink(
            input.join(format!("off/{n}.off")),
            sample.join(format!("off/{n}.off")),
        )
        .unwrap();
        std::os::unix::fs::symlink(input.join(format!("seg/{n}")), sample.join(format!("seg/{n}"))).unwrap();
    }
    let ds = tmp.path().join("ds");
    psb::import(&sample, &ds, &ImportOptions::default()).unwrap();
    let idx = DatasetIndex::load(&ds).unwrap();
    assert_eq!(idx.shapes.len(), 2);
    let glbs = tmp.path().join("glb");
    std::fs::create_dir_all(&glbs).unwrap();
    let mut originals = BTreeMap::new();
    for e in &idx.shapes {
        let file = ds.join(&e.file);
        let shape = load_shape(&file).unwrap();
        let folder = file.parent().unwrap();
        let out = glbs.join(format!("{}.glb", shape.id));
        export_shape(&shape, Some(folder), &out, &ExportOptions::default()).unwrap();
        let back = read_gltf(&out).unwrap();
        assert_same_shape(&back.shape, &shape);
        for (k, part) in shape.parts.iter().enumerate() {
            let want = &read_obj(folder.join(part.mesh.as_ref().unwrap())).unwrap()[0].mesh;
            let got = back.meshes[k].as_ref().expect("part mesh");
            assert_eq!(got.positions.len(), want.positions.len());
            assert_eq!(got.triangles, want.triangles);
            let d = shape.diagonal();
            for (a, b) in got.positions.iter().zip(&want.positions) {
                assert!((a - b).norm() <= 1e-6 * d.max(1.0), "{a} vs {b}");
            }
        }
        originals.insert(shape.id.clone(), (shape, folder.to_path_buf()));
    }
    // The CLI imports the folder of GLB files into a dataset with the meshes.
    let ds2 = tmp.path().join("ds2");
    let o = Command::new(env!("CARGO_BIN_EXE_scores"))
        .args(["import", "glb"])
        .arg(&glbs)
        .arg("-o")
        .arg(&ds2)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(stdout.contains("2 rebuilt exactly"), "{stdout}");
    let idx2 = DatasetIndex::load(&ds2).unwrap();
    assert_eq!(idx2.shapes.len(), 2);
    for e in &idx2.shapes {
        let file = ds2.join(&e.file);
        let shape = load_shape(&file).unwrap();
        let (orig, folder) = &originals[&shape.id];
        assert_eq!(shape.hierarchy, orig.hierarchy);
        for (a, b) in shape.parts.iter().zip(&orig.parts) {
            let ma = &read_obj(file.parent().unwrap().join(a.mesh.as_ref().unwrap())).unwrap()[0].mesh;
            let mb = &read_obj(folder.join(b.mesh.as_ref().unwrap())).unwrap()[0].mesh;
            assert_eq!(ma.positions.len(), mb.positions.len());
            assert_eq!(ma.triangles.len(), mb.triangles.len());
            assert!(a.obb.max_param_diff(&b.obb) <= 1e-6);
        }
    }
}

/// A GLB of the given JSON root and binary chunk.
fn glb(root: &json::Root, bin: &[u8]) -> Vec<u8> {
    let mut text = json::serialize::to_string(root).unwrap().into_bytes();
    while !text.len().is_multiple_of(4) {
        text.push(b' ');
    }
    let mut bin = bin.to_vec();
    while !bin.len().is_multiple_of(4) {
        bin.push(0);
    }
    let total = 12 + 8 + text.len() + 8 + bin.len();
    let mut out = Vec::new();
    out.extend_from_slice(b"glTF");
    out.extend_from_slice(&2u32.to_le_bytes());
    out.extend_from_slice(&(total as u32).to_le_bytes());
    out.extend_from_slice(&(text.len() as u32).to_le_bytes());
    out.extend_from_slice(b"JSON");
    out.extend_from_slice(&text);
    out.extend_from_slice(&(bin.len() as u32).to_le_bytes());
    out.extend_from_slice(b"BIN\0");
    out.extend_from_slice(&bin);
    out
}

const TETRA: [[f32; 3]; 4] = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];

/// Two mesh nodes: `inner` (child of a translated, scaled parent, itself translated) and `outer`
/// at the root; the outer mesh also has a point primitive. `count` is the position count.
fn two_node_file(count: usize) -> Vec<u8> {
    let mut root = json::Root::default();
    let bin: Vec<u8> = TETRA
        .iter()
        .flatten()
        .flat_map(|x| x.to_le_bytes())
        .chain(
            [0u32, 2, 1, 0, 1, 3, 1, 2, 3, 0, 3, 2]
                .iter()
                .flat_map(|i| i.to_le_bytes()),
        )
        .collect();
    let buffer = root.push(json::Buffer {
        byte_length: USize64::from(bin.len()),
        extensions: None,
        extras: None,
        name: None,
        uri: None,
    });
    let view = |root: &mut json::Root, offset: usize, len: usize| {
        root.push(json::buffer::View {
            buffer,
            byte_length: USize64::from(len),
            byte_offset: Some(USize64::from(offset)),
            byte_stride: None,
            extensions: None,
            extras: None,
            name: None,
            target: None,
        })
    };
    let pv = view(&mut root, 0, 48);
    let iv = view(&mut root, 48, 48);
    let acc = |view, count: usize, c, t| json::Accessor {
        buffer_view: Some(view),
        byte_offset: None,
        count: USize64::from(count),
        component_type: Valid(json::accessor::GenericComponentType(c)),
        extensions: None,
        extras: None,
        type_: Valid(t),
        min: Some(json::Value::from(vec![0.0, 0.0, 0.0])),
        max: Some(json::Value::from(vec![1.0, 1.0, 1.0])),
        name: None,
        normalized: false,
        sparse: None,
    };
    use json::accessor::{ComponentType, Type};
    let pa = root.push(acc(pv, count, ComponentType::F32, Type::Vec3));
    let mut ia_acc = acc(iv, 12, ComponentType::U32, Type::Scalar);
    (ia_acc.min, ia_acc.max) = (None, None);
    let ia = root.push(ia_acc);
    let prim = |indices, mode| json::mesh::Primitive {
        attributes: [(Valid(json::mesh::Semantic::Positions), pa)].into(),
        extensions: None,
        extras: None,
        indices,
        material: None,
        mode: Valid(mode),
        targets: None,
    };
    let mesh = |root: &mut json::Root, name: &str, prims| {
        root.push(json::Mesh {
            extensions: None,
            extras: None,
            name: Some(name.into()),
            primitives: prims,
            weights: None,
        })
    };
    let m1 = mesh(
        &mut root,
        "m_inner",
        vec![prim(Some(ia), json::mesh::Mode::Triangles)],
    );
    let m2 = mesh(
        &mut root,
        "m_outer",
        vec![
            prim(Some(ia), json::mesh::Mode::Triangles),
            prim(None, json::mesh::Mode::Points),
        ],
    );
    let inner = root.push(json::Node {
        mesh: Some(m1),
        name: Some("inner".into()),
        translation: Some([0.0, 0.0, 1.0]),
        ..Default::default()
    });
    let parent = root.push(json::Node {
        name: Some("parent".into()),
        translation: Some([1.0, 2.0, 3.0]),
        scale: Some([2.0, 2.0, 2.0]),
        children: Some(vec![inner]),
        ..Default::default()
    });
    // The outer node has no name: its label is its mesh's.
    let outer = root.push(json::Node {
        mesh: Some(m2),
        translation: Some([10.0, 0.0, 0.0]),
        ..Default::default()
    });
    let scene = root.push(json::Scene {
        extensions: None,
        extras: None,
        name: None,
        nodes: vec![parent, outer],
    });
    root.scene = Some(scene);
    glb(&root, &bin)
}

#[test]
fn other_files_get_world_transforms_and_one_part_per_mesh_node() {
    let g = parse_gltf(&two_node_file(4), Path::new("two.glb"), "two").unwrap();
    assert!(!g.exact);
    let s = &g.shape;
    assert_eq!(s.id, "two");
    assert_eq!(s.parts.len(), 2);
    assert_eq!(s.parts[0].label.as_deref(), Some("inner"));
    assert_eq!(s.parts[1].label.as_deref(), Some("m_outer"));
    // inner: world = (1,2,3) + 2 * (v + (0,0,1)).
    let inner = g.meshes[0].as_ref().unwrap();
    let want: Vec<[f64; 3]> = TETRA
        .iter()
        .map(|v| {
            [
                1.0 + 2.0 * v[0] as f64,
                2.0 + 2.0 * v[1] as f64,
                3.0 + 2.0 * (v[2] as f64 + 1.0),
            ]
        })
        .collect();
    for (p, w) in inner.positions.iter().zip(&want) {
        assert!((p - scores::geom::Vec3::from(*w)).norm() < 1e-6, "{p} vs {w:?}");
    }
    let outer = g.meshes[1].as_ref().unwrap();
    assert_eq!(outer.positions[1], scores::geom::Vec3::new(11.0, 0.0, 0.0));
    assert_eq!(outer.triangles.len(), 4, "the point primitive adds no triangles");
    assert!(g.notes.iter().any(|n| n.contains("Points")), "{:?}", g.notes);
    // Boxes are fitted to the placed meshes: the inner one spans 2 units from (1,2,5).
    let (lo, hi) = s.parts[0].obb.aabb();
    assert!(
        (lo - scores::geom::Vec3::new(1.0, 2.0, 5.0)).norm() < 1e-3,
        "{lo}"
    );
    assert!(
        (hi - scores::geom::Vec3::new(3.0, 4.0, 7.0)).norm() < 1e-3,
        "{hi}"
    );
    assert!(s.hierarchy.is_some());
}

#[test]
fn bad_files_are_errors_not_panics() {
    // More positions than the buffer holds.
    let e = parse_gltf(&two_node_file(1000), Path::new("big.glb"), "big")
        .unwrap_err()
        .to_string();
    assert!(e.contains("big.glb"), "{e}");
    // Every truncation and many one-byte corruptions of a real export.
    let shape = scores::render::sample_chair();
    let parts = placed_parts(&shape, None, true).unwrap();
    let bytes = to_glb(&shape, &parts, &[]).unwrap();
    assert!(parse_gltf(&bytes, Path::new("c.glb"), "c").unwrap().exact);
    for cut in (0..bytes.len()).step_by(97) {
        assert!(
            parse_gltf(&bytes[..cut], Path::new("c.glb"), "c").is_err(),
            "cut at {cut}"
        );
    }
    for at in (0..bytes.len()).step_by(13) {
        let mut b = bytes.clone();
        b[at] ^= 0x5a;
        let _ = parse_gltf(&b, Path::new("c.glb"), "c"); // may parse, must not panic
    }
    // Our extras naming part 2 twice (and part 3 never): same length, so the container holds.
    let mut b = bytes.clone();
    let (from, to) = (b"\"part\":3,\"prov", b"\"part\":2,\"prov");
    let at = b
        .windows(from.len())
        .position(|w| w == from)
        .expect("part 3 extras");
    b[at..at + to.len()].copy_from_slice(to);
    let e = parse_gltf(&b, Path::new("d.glb"), "d").unwrap_err().to_string();
    assert!(e.contains("d.glb") && e.contains("part 2 appears twice"), "{e}");
}
