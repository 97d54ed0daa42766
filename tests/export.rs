//! Exports of the synthetic chair read back: OBJ (own parser), GLB (the `gltf` crate), PLY.

use scores::io::export::{
    export_shape, placed_parts, to_glb, to_obj, to_ply, ExportOptions, Format, PlacedPart,
};
use scores::render::{part_colors, sample_chair, ColorBy};
use std::collections::BTreeMap;
use std::path::Path;

/// Objects of an OBJ file in order: name and vertex positions; faces as global 0-based indices.
#[allow(clippy::type_complexity)]
fn parse_obj(text: &str) -> (Vec<(String, Vec<[f64; 3]>)>, Vec<[usize; 3]>, Vec<String>) {
    let mut objects: Vec<(String, Vec<[f64; 3]>)> = Vec::new();
    let mut faces = Vec::new();
    let mut materials = Vec::new();
    for line in text.lines() {
        let w: Vec<&str> = line.split_whitespace().collect();
        match w.first().copied() {
            Some("o") => objects.push((w[1].to_string(), Vec::new())),
            Some("usemtl") => materials.push(w[1].to_string()),
            Some("v") => {
                let p = [1, 2, 3].map(|k| w[k].parse::<f64>().unwrap());
                objects.last_mut().expect("vertex before any object").1.push(p);
            }
            Some("f") => faces.push([1, 2, 3].map(|k| w[k].parse::<usize>().unwrap() - 1)),
            _ => {}
        }
    }
    (objects, faces, materials)
}

fn chair_parts() -> Vec<PlacedPart> {
    placed_parts(&sample_chair(), None, true).unwrap()
}

#[test]
fn obj_round_trip_keeps_every_vertex() {
    let shape = sample_chair();
    let parts = chair_parts();
    let text = to_obj(&shape, &parts, Some("chair.mtl"));
    let (objects, faces, materials) = parse_obj(&text);
    assert_eq!(objects.len(), 10);
    assert_eq!(faces.len(), 120);
    assert!(text.contains("mtllib chair.mtl"));
    let mut base = 0;
    for ((name, verts), p) in objects.iter().zip(&parts) {
        assert_eq!(verts.len(), p.mesh.positions.len(), "{name}");
        for (v, q) in verts.iter().zip(&p.mesh.positions) {
            for k in 0..3 {
                assert!((v[k] - q[k]).abs() < 1e-9, "{name}: {v:?} vs {q}");
            }
        }
        base += verts.len();
    }
    assert_eq!(base, 80);
    // Faces index the right objects' vertices.
    for (t, f) in faces.iter().enumerate() {
        let obj = t / 12;
        assert!(f.iter().all(|&i| i / 8 == obj), "face {t}: {f:?}");
    }
    // Names: part, label, copy number; materials by part.
    let names: Vec<&str> = objects.iter().map(|o| o.0.as_str()).collect();
    assert_eq!(names[0], "p2_leg");
    assert_eq!(names[3], "p2_leg_c3");
    assert!(names.contains(&"p4_arm_support_c1"));
    assert_eq!(materials[0], "part2");
}

#[test]
fn obj_export_writes_mtl_and_part_meshes() {
    let dir = tempfile::tempdir().unwrap();
    let mesh =
        "v 0.2 0.45 0.2\nv -0.2 0.45 0.2\nv 0 0.45 -0.2\nv 0 0.5 0\nf 1 2 4\nf 2 3 4\nf 3 1 4\nf 1 3 2\n";
    std::fs::write(dir.path().join("seat.obj"), mesh).unwrap();
    let mut shape = sample_chair();
    shape.parts[0].mesh = Some("seat.obj".into());
    let colors = part_colors(&shape, &ColorBy::Part);
    let out = dir.path().join("out/chair.obj");
    let opts = ExportOptions {
        colors: colors.clone(),
        ..Default::default()
    };
    let report = export_shape(&shape, Some(dir.path()), &out, &opts).unwrap();
    assert_eq!(report.files, vec![out.clone(), dir.path().join("out/chair.mtl")]);
    assert_eq!((report.instances, report.from_meshes), (10, 1));
    assert_eq!(report.vertices, 9 * 8 + 4);
    let (objects, faces, _) = parse_obj(&std::fs::read_to_string(&out).unwrap());
    let seat = objects.iter().find(|o| o.0 == "p0_seat").unwrap();
    // The mesh reader numbers vertices in order of first use, so compare as sets.
    let mut got = seat.1.clone();
    got.sort_by(|a, b| a.partial_cmp(b).unwrap());
    let mut want = vec![
        [0.2, 0.45, 0.2],
        [-0.2, 0.45, 0.2],
        [0.0, 0.45, -0.2],
        [0.0, 0.5, 0.0],
    ];
    want.sort_by(|a, b| a.partial_cmp(b).unwrap());
    assert_eq!(got, want);
    assert_eq!(faces.len(), 9 * 12 + 4);
    let mtl = std::fs::read_to_string(dir.path().join("out/chair.mtl")).unwrap();
    assert_eq!(mtl.matches("newmtl").count(), 5);
    let [r, g, b] = colors[1].map(|c| c as f64 / 255.0);
    assert!(
        mtl.contains(&format!("newmtl part1\nKa 0 0 0\nKd {r:.4} {g:.4} {b:.4}")),
        "{mtl}"
    );
    // Never overwrites a part mesh.
    let err = export_shape(&shape, Some(dir.path()), &dir.path().join("seat.obj"), &opts).unwrap_err();
    assert!(err.to_string().contains("overwrite"), "{err}");
    assert_eq!(
        std::fs::read_to_string(dir.path().join("seat.obj")).unwrap(),
        mesh
    );
}

#[test]
fn format_comes_from_the_extension() {
    assert_eq!(Format::from_path(Path::new("a/b.OBJ")).unwrap(), Format::Obj);
    assert_eq!(Format::from_path(Path::new("b.ply")).unwrap(), Format::Ply);
    assert_eq!(Format::from_path(Path::new("b.glb")).unwrap(), Format::Glb);
    for bad in ["b.gltf", "b", "b.stl"] {
        let e = Format::from_path(Path::new(bad)).unwrap_err().to_string();
        assert!(e.contains(bad) && e.contains(".glb"), "{e}");
    }
}

#[test]
fn glb_parses_with_gltf_and_matches_the_boxes() {
    let shape = sample_chair();
    let parts = chair_parts();
    let colors = part_colors(&shape, &ColorBy::Part);
    let bytes = to_glb(&shape, &parts, &colors).unwrap();
    // Container: header length is the file length; chunks are 4-byte aligned.
    assert_eq!(&bytes[..4], b"glTF");
    assert_eq!(
        u32::from_le_bytes(bytes[8..12].try_into().unwrap()) as usize,
        bytes.len()
    );
    let json_len = u32::from_le_bytes(bytes[12..16].try_into().unwrap()) as usize;
    assert_eq!(json_len % 4, 0);
    assert_eq!(bytes.len() % 4, 0);

    let gltf = gltf::Gltf::from_slice(&bytes).expect("valid glTF");
    let blob = gltf.blob.as_deref().expect("binary chunk");
    assert_eq!(gltf.meshes().count(), 10);
    // Mesh nodes first, then one group per adjacency / symmetry node, then the shape's root.
    let h = shape.hierarchy.as_ref().unwrap();
    let groups = h
        .nodes
        .iter()
        .filter(|n| !matches!(n, scores::structure::Node::Leaf { .. }))
        .count();
    assert!(groups >= 3, "the chair has groups ({groups})");
    assert_eq!(gltf.nodes().count(), 10 + groups + 1);
    assert_eq!(gltf.materials().count(), 5);
    let scene = gltf.default_scene().expect("default scene");
    let top: Vec<_> = scene.nodes().collect();
    assert_eq!(top.len(), 1);
    assert_eq!(top[0].name(), Some(shape.id.as_str()));
    // The tree under the root reaches every node once; adjacency groups have two children and
    // symmetry groups their generator plus one node per further instance.
    let mut stack = vec![top[0].clone()];
    let mut reached = 0;
    while let Some(n) = stack.pop() {
        reached += 1;
        let kids: Vec<_> = n.children().collect();
        let name = n.name().unwrap_or("");
        if name.starts_with("adj_") {
            assert_eq!(kids.len(), 2, "{name}");
        } else if let Some(rest) = name.strip_prefix("sym_") {
            assert!(rest.ends_with("reflect") || rest.ends_with("rotate") || rest.ends_with("translate"));
            assert!(kids.len() >= 2, "{name}");
        }
        assert_eq!(
            n.mesh().is_some(),
            kids.is_empty(),
            "{name}: mesh nodes are the leaves"
        );
        stack.extend(kids);
    }
    assert_eq!(reached, gltf.nodes().count());
    for (node, p) in gltf.nodes().filter(|n| n.mesh().is_some()).zip(&parts) {
        let extras: serde_json::Value = serde_json::from_str(node.extras().as_ref().unwrap().get()).unwrap();
        assert_eq!(extras["part"], p.instance.part);
        assert_eq!(extras["instance"], p.instance.instance);
        let mesh = node.mesh().unwrap();
        let prim = mesh.primitives().next().unwrap();
        assert_eq!(prim.mode(), gltf::mesh::Mode::Triangles);
        assert_eq!(prim.material().index(), Some(p.instance.part));
        let reader = prim.reader(|b| (b.index() == 0).then_some(blob));
        let positions: Vec<[f32; 3]> = reader.read_positions().unwrap().collect();
        let normals: Vec<[f32; 3]> = reader.read_normals().unwrap().collect();
        let indices: Vec<u32> = reader.read_indices().unwrap().into_u32().collect();
        assert_eq!(positions.len(), 24, "boxes get 4 vertices per face");
        assert_eq!(normals.len(), 24);
        assert_eq!(indices.len(), 36);
        assert!(indices.iter().all(|&i| i < 24));
        for n in &normals {
            let len = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
            assert!((len - 1.0).abs() < 1e-6);
        }
        // Accessor bounds equal the data's and the box's axis-aligned bounds.
        let bb = prim.bounding_box();
        let (lo, hi) = p.instance.obb.aabb();
        for k in 0..3 {
            assert!((bb.min[k] as f64 - lo[k]).abs() < 1e-6 && (bb.max[k] as f64 - hi[k]).abs() < 1e-6);
            let data_min = positions.iter().map(|v| v[k]).fold(f32::INFINITY, f32::min);
            let data_max = positions.iter().map(|v| v[k]).fold(f32::NEG_INFINITY, f32::max);
            assert_eq!((data_min, data_max), (bb.min[k], bb.max[k]));
        }
        // Flat normals point out of the box.
        for (v, n) in positions.iter().zip(&normals) {
            let c = p.instance.obb.center;
            let out: f64 = (0..3).map(|k| (v[k] as f64 - c[k]) * n[k] as f64).sum();
            assert!(out > 0.0);
        }
    }
    let names: std::collections::BTreeSet<_> = gltf.nodes().map(|n| n.name().unwrap().to_string()).collect();
    assert_eq!(names.len(), gltf.nodes().count(), "node names are unique");
    let seat = gltf.materials().next().unwrap();
    let want = colors[0].map(|c| {
        let c = c as f32 / 255.0;
        ((c + 0.055) / 1.055).powf(2.4)
    });
    let got = seat.pbr_metallic_roughness().base_color_factor();
    for k in 0..3 {
        assert!((got[k] - want[k]).abs() < 1e-6);
    }
}

#[test]
fn glb_of_part_meshes_has_smooth_normals() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(
        dir.path().join("leg.obj"),
        "v 0.2 0 0.2\nv 0.25 0 0.2\nv 0.2 0 0.25\nv 0.2 0.4 0.2\nf 1 3 2\nf 1 2 4\nf 2 3 4\nf 3 1 4\n",
    )
    .unwrap();
    let mut shape = sample_chair();
    shape.parts[2].mesh = Some("leg.obj".into());
    let out = dir.path().join("chair.glb");
    export_shape(&shape, Some(dir.path()), &out, &ExportOptions::default()).unwrap();
    let gltf = gltf::Gltf::from_slice(&std::fs::read(&out).unwrap()).unwrap();
    let blob = gltf.blob.as_deref().unwrap();
    let counts: Vec<usize> = gltf
        .meshes()
        .map(|m| {
            m.primitives()
                .next()
                .unwrap()
                .reader(|_| Some(blob))
                .read_positions()
                .unwrap()
                .count()
        })
        .collect();
    // Four leg copies (mesh, shared vertices), then seat, back and four arm boxes.
    assert_eq!(counts, vec![4, 4, 4, 4, 24, 24, 24, 24, 24, 24]);
    // The mirrored copy of the leg is mirrored (x negated), not rotated.
    let copy = gltf.meshes().nth(1).unwrap();
    let first = copy
        .primitives()
        .next()
        .unwrap()
        .reader(|_| Some(blob))
        .read_positions()
        .unwrap()
        .next();
    assert_eq!(first, Some([-0.2, 0.0, 0.2]));
}

fn ply_header(bytes: &[u8]) -> (Vec<String>, usize) {
    let end = bytes.windows(11).position(|w| w == b"end_header\n").unwrap() + 11;
    let text = std::str::from_utf8(&bytes[..end]).unwrap();
    (text.lines().map(str::to_string).collect(), end)
}

#[test]
fn ply_binary_and_ascii_parse_back() {
    let shape = sample_chair();
    let parts = chair_parts();
    let colors = part_colors(&shape, &ColorBy::Part);
    let bin = to_ply(&shape, &parts, &colors, false).unwrap();
    let (header, body) = ply_header(&bin);
    assert_eq!(header[0], "ply");
    assert_eq!(header[1], "format binary_little_endian 1.0");
    let elements: BTreeMap<&str, usize> = header
        .iter()
        .filter_map(|l| l.strip_prefix("element "))
        .map(|l| {
            let (name, n) = l.split_once(' ').unwrap();
            (name, n.parse().unwrap())
        })
        .collect();
    assert_eq!(elements, BTreeMap::from([("vertex", 80), ("face", 120)]));
    assert_eq!(bin.len() - body, 80 * 15 + 120 * 13);
    let f32_at = |o: usize| f32::from_le_bytes(bin[o..o + 4].try_into().unwrap());
    // Vertex 8 is the first of the second instance: the leg's mirror copy.
    let v8 = body + 8 * 15;
    let want = parts[1].mesh.positions[0];
    for k in 0..3 {
        assert_eq!(f32_at(v8 + 4 * k), want[k] as f32);
    }
    assert_eq!(bin[v8 + 12..v8 + 15], colors[2]);
    let faces = body + 80 * 15;
    for f in 0..120 {
        let o = faces + f * 13;
        assert_eq!(bin[o], 3);
        for k in 0..3 {
            let i = i32::from_le_bytes(bin[o + 1 + 4 * k..o + 5 + 4 * k].try_into().unwrap());
            assert_eq!(i as usize / 8, f / 12, "face {f} indexes its own instance");
        }
    }

    let ascii = to_ply(&shape, &parts, &colors, true).unwrap();
    let (header, body) = ply_header(&ascii);
    assert_eq!(header[1], "format ascii 1.0");
    let lines: Vec<&str> = std::str::from_utf8(&ascii[body..]).unwrap().lines().collect();
    assert_eq!(lines.len(), 200);
    let v: Vec<f32> = lines[8].split(' ').take(3).map(|x| x.parse().unwrap()).collect();
    assert_eq!(v, (0..3).map(|k| want[k] as f32).collect::<Vec<_>>());
    let f: Vec<usize> = lines[80].split(' ').map(|x| x.parse().unwrap()).collect();
    assert_eq!(f.len(), 4);
    assert_eq!(f[0], 3);
    assert!(f[1..].iter().all(|&i| i < 8));
}

#[test]
fn huge_coordinates_are_refused_by_f32_formats() {
    use scores::geom::{Obb, Vec3};
    use scores::structure::{Part, Shape};
    let shape = Shape::new(
        "huge",
        vec![Part::from_obb(Obb::axis_aligned(
            Vec3::new(1e300, 0.0, 0.0),
            Vec3::repeat(1.0),
        ))],
        None,
    );
    // Beyond the coordinate limit every format refuses the shape before writing, by part.
    let e = placed_parts(&shape, None, true).unwrap_err().to_string();
    assert!(e.contains("part 0") && e.contains("at most 1e6"), "{e}");
    // Within it, OBJ keeps f64 text exactly.
    let mut near = shape.clone();
    near.parts[0].obb.center.x = 999_999.25;
    let parts = placed_parts(&near, None, true).unwrap();
    let (objects, _, _) = parse_obj(&to_obj(&near, &parts, None));
    assert_eq!(objects[0].1[0][0], 999_999.25 - 0.5);
    assert!(to_glb(&near, &parts, &[]).is_ok() && to_ply(&near, &parts, &[], false).is_ok());
}
