//! StructureNet hierarchy JSON: round trips of the real GRASS chairs (needs the shared data:
//! fails without it unless SCORES_SKIP_DATA_TESTS is set) and the `import` / `export` commands.

use scores::io::grass::{self, GrassData};
use scores::io::structurenet::{from_structurenet, from_structurenet_with_origin, to_structurenet, Origin};
use scores::io::{save_shape, DatasetIndex};
use scores::render::sample_chair;
use scores::structure::Shape;
use serde_json::Value;
use std::path::Path;
use std::process::{Command, Output};

/// Checks the file as StructureNet's `load_object` reads it: every node has an integer id, a
/// string label and 12 numbers of box; `children` only on internal nodes; edges name valid
/// child indices and one of the four types. Returns the leaf boxes.
fn check_as_structurenet_reads(v: &Value) -> Vec<[f64; 12]> {
    let mut leaves = Vec::new();
    let mut stack = vec![v];
    while let Some(n) = stack.pop() {
        assert!(n["id"].is_u64(), "{n}");
        assert!(n["label"].is_string());
        let b: Vec<f64> = n["box"]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap())
            .collect();
        assert_eq!(b.len(), 12);
        match n.get("children") {
            None => leaves.push(b.try_into().unwrap()),
            Some(c) => {
                let c = c.as_array().unwrap();
                assert!(!c.is_empty());
                for e in n.get("edges").and_then(Value::as_array).into_iter().flatten() {
                    for key in ["part_a", "part_b"] {
                        assert!((e[key].as_u64().unwrap() as usize) < c.len(), "{e}");
                    }
                    let t = e["type"].as_str().unwrap();
                    assert!(["ADJ", "ROT_SYM", "TRANS_SYM", "REF_SYM"].contains(&t), "{t}");
                    if t != "ADJ" {
                        let len = e["params"].as_array().unwrap().len();
                        assert_eq!(
                            len,
                            [("ROT_SYM", 7), ("TRANS_SYM", 3), ("REF_SYM", 6)]
                                .iter()
                                .find(|x| x.0 == t)
                                .unwrap()
                                .1
                        );
                    }
                }
                stack.extend(c.iter());
            }
        }
    }
    leaves
}

fn assert_same_shape(back: &Shape, s: &Shape) {
    assert_eq!(back.id, s.id);
    assert_eq!(back.category, s.category);
    assert_eq!(back.hierarchy, s.hierarchy, "{}", s.id);
    assert_eq!(back.parts.len(), s.parts.len());
    for (a, b) in back.parts.iter().zip(&s.parts) {
        assert!(a.obb.max_param_diff(&b.obb) <= 1e-6, "{}", s.id);
        assert_eq!(
            (&a.label, &a.mesh, &a.provenance),
            (&b.label, &b.mesh, &b.provenance)
        );
    }
}

#[test]
fn grass_chairs_round_trip_through_structurenet() {
    let Some(op) = scores::shared_data_for_test(&format!("grass-chairs/{}", grass::OP_FILE)) else {
        return;
    };
    let data = GrassData::read(op.parent().unwrap()).unwrap();
    let (mut checked, mut implied, mut from_tree) = (0, 0, 0);
    for i in 0..100 {
        let Ok(d) = data.decode(i) else { continue };
        let s = d.shape;
        let v = to_structurenet(&s).unwrap();
        assert_eq!(v["label"], "chair");
        let leaves = check_as_structurenet_reads(&v);
        // Every placed box (implied symmetry copies included) is a leaf of its own.
        let placed = s.placed_boxes();
        assert_eq!(leaves.len(), placed.len(), "{}", s.id);
        for p in &placed {
            let q = p.obb.to_params();
            let near = leaves
                .iter()
                .any(|l| l.iter().zip(&q).all(|(a, b)| (a - b).abs() <= 1e-9));
            assert!(
                near,
                "{}: placed box of part {} copy {} is no leaf",
                s.id, p.part, p.instance
            );
        }
        implied += placed.len() - s.parts.len();
        let back = from_structurenet(&serde_json::to_string(&v).unwrap(), Path::new("x.json")).unwrap();
        assert_same_shape(&back, &s);
        checked += 1;

        // Without our keys (as StructureNet's own files are), every box is a part and the
        // hierarchy comes from the tree.
        let mut plain = v.clone();
        strip_our_keys(&mut plain);
        let (p, origin) = from_structurenet_with_origin(&plain.to_string(), Path::new("p.json")).unwrap();
        p.validate().unwrap();
        assert_eq!(p.parts.len(), placed.len(), "{}", s.id);
        assert_eq!(p.placed_boxes().len(), placed.len(), "{}", s.id);
        assert_eq!(p.category.as_deref(), Some("chair"));
        from_tree += usize::from(origin == Origin::Tree);
    }
    assert!(checked >= 95, "only {checked} of the first 100 chairs decoded");
    assert!(implied > 100, "the chairs have implied copies ({implied})");
    eprintln!("{from_tree} of {checked} plain files got their hierarchy from the tree");
    assert!(from_tree * 10 >= checked * 9, "{from_tree} of {checked}");
}

fn strip_our_keys(v: &mut Value) {
    let mut stack = vec![v];
    while let Some(n) = stack.pop() {
        let o = n.as_object_mut().unwrap();
        o.remove("scores");
        o.remove("scores_shape");
        if let Some(Value::Array(c)) = o.get_mut("children") {
            stack.extend(c.iter_mut());
        }
    }
}

fn scores(dir: &Path, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_scores"))
        .args(args)
        .current_dir(dir)
        .output()
        .unwrap()
}

#[test]
fn export_and_import_commands() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    let chair = sample_chair();
    save_shape(&chair, dir.join("chair.json")).unwrap();

    // A .json output needs the format named.
    let o = scores(dir, &["export", "chair.json", "-o", "hier/chair.json"]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("--format structurenet"));

    let o = scores(
        dir,
        &[
            "export",
            "chair.json",
            "-o",
            "hier/chair.json",
            "--format",
            "structurenet",
        ],
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = std::fs::read_to_string(dir.join("hier/chair.json")).unwrap();
    let v: Value = serde_json::from_str(&text).unwrap();
    check_as_structurenet_reads(&v);
    std::fs::write(dir.join("hier/train.txt"), "chair\n").unwrap();

    // Other formats still follow the extension.
    let o = scores(dir, &["export", "chair.json", "-o", "chair.ply"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));

    let o = scores(dir, &["import", "structurenet", "hier", "-o", "ds"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let idx = DatasetIndex::load(dir.join("ds")).unwrap();
    assert_eq!(idx.kind, "structurenet");
    assert_eq!(idx.shapes.len(), 1);
    assert_eq!(idx.shapes[0].split, scores::io::Split::Train);
    let back = idx.load_shapes(dir.join("ds"), None).unwrap();
    assert_same_shape(&back[0], &chair);

    // PartNet's --splits is refused for other importers.
    let o = scores(
        dir,
        &["import", "structurenet", "hier", "-o", "ds2", "--splits", "hier"],
    );
    assert!(!o.status.success());
}
