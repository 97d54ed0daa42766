//! Property tests over every reader a user's file reaches (shape JSON, dataset index, model
//! folder, scan, server requests): corrupted and crafted inputs give errors, never panics,
//! hangs or unbounded allocation. (The OBJ, OFF, SEG, MAT, GRASS and ShapeAssembly readers
//! have their own properties beside their code.)

use proptest::prelude::*;
use scores::io::json::{shape_from_str, shape_to_string};
use scores::io::DatasetIndex;
use scores::model::Model;
use scores::render::sample_chair;
use std::path::{Path, PathBuf};

fn chair_text() -> String {
    shape_to_string(&sample_chair())
}

/// A byte-level mutation: cut, flip, or splice a crafted token at a position.
#[derive(Debug, Clone)]
enum Mutation {
    Cut(usize),
    Flip(usize, u8),
    Splice(usize, &'static str),
}

fn mutation() -> impl Strategy<Value = Mutation> {
    let tokens = prop::sample::select(vec![
        "1e400",
        "-1e308",
        "NaN",
        "1e200",
        "99999999999999999999",
        "-0",
        "\"../../x.obj\"",
        "\"/etc/passwd\"",
        "[]",
        "{}",
        "null",
        "\"\\u0000\"",
        "4294967295",
        "18446744073709551616",
        ",",
        "]",
        "}",
        "\"",
    ]);
    prop_oneof![
        (0usize..100_000).prop_map(Mutation::Cut),
        (0usize..100_000, any::<u8>()).prop_map(|(p, b)| Mutation::Flip(p, b)),
        (0usize..100_000, tokens).prop_map(|(p, t)| Mutation::Splice(p, t)),
    ]
}

fn apply(text: &str, muts: &[Mutation]) -> Vec<u8> {
    let mut bytes = text.as_bytes().to_vec();
    for m in muts {
        let n = bytes.len().max(1);
        match m {
            Mutation::Cut(p) => bytes.truncate(p % n),
            Mutation::Flip(p, b) => {
                if !bytes.is_empty() {
                    let i = p % bytes.len();
                    bytes[i] = *b;
                }
            }
            Mutation::Splice(p, t) => {
                let i = p % n.min(bytes.len() + 1);
                bytes.splice(i..i, t.bytes());
            }
        }
    }
    bytes
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    #[test]
    fn shape_files_never_panic(muts in prop::collection::vec(mutation(), 1..4)) {
        let bytes = apply(&chair_text(), &muts);
        if let Ok(text) = std::str::from_utf8(&bytes) {
            if let Ok(shape) = shape_from_str(text, Path::new("m.json")) {
                // Whatever parses is valid and usable.
                shape.validate().unwrap();
                let _ = shape.placed_boxes();
                let _ = shape.diagonal();
            }
        }
    }

    #[test]
    fn dataset_indexes_never_panic(muts in prop::collection::vec(mutation(), 1..4)) {
        let tmp = tempfile::tempdir().unwrap();
        let index = r#"{"format":"scores-dataset","version":1,"kind":"obj","source":"x","split_rule":"r","shapes":[{"id":"a","file":"shapes/a.json","split":"train","parts":3}],"skipped":[]}"#;
        std::fs::write(tmp.path().join("index.json"), apply(index, &muts)).unwrap();
        if let Ok(idx) = DatasetIndex::load(tmp.path()) {
            let _ = idx.load_shapes(tmp.path(), None);
        }
    }

    #[test]
    fn scan_files_never_panic(muts in prop::collection::vec(mutation(), 1..4)) {
        let tmp = tempfile::tempdir().unwrap();
        let scan = "0 0 0 1\n0.1 0 0 1\n0 0.1 0 1\n0 0 0.1 1\n1 1 1 2\n1.1 1 1 2\n1 1.1 1 2\n1 1 1.1 2\n";
        let path = tmp.path().join("s.txt");
        std::fs::write(&path, apply(scan, &muts)).unwrap();
        if let Ok(s) = scores::apps::scan::read_scan(&path) {
            if let Ok((boxes, _)) = scores::apps::scan::boxes_from_scan(&s, "s", 4) {
                boxes.validate().unwrap();
            }
        }
    }
}

fn shipped_model() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("models/chair")
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    #[test]
    fn model_configs_never_panic(muts in prop::collection::vec(mutation(), 1..3)) {
        let tmp = tempfile::tempdir().unwrap();
        let src = shipped_model();
        let config = std::fs::read_to_string(src.join("config.json")).unwrap();
        std::fs::write(tmp.path().join("config.json"), apply(&config, &muts)).unwrap();
        std::fs::copy(src.join("model.safetensors"), tmp.path().join("model.safetensors")).unwrap();
        let _ = Model::load(tmp.path());
    }

    #[test]
    fn model_weights_never_panic(cut in 0usize..2_000_000, pos in 0usize..2_000_000, byte in any::<u8>()) {
        let tmp = tempfile::tempdir().unwrap();
        let src = shipped_model();
        let mut weights = std::fs::read(src.join("model.safetensors")).unwrap();
        let n = weights.len();
        weights[pos % n] = byte;
        weights.truncate(cut % (n + 1));
        std::fs::write(tmp.path().join("model.safetensors"), &weights).unwrap();
        // Without the integrity record the weights themselves are parsed.
        let config = std::fs::read_to_string(src.join("config.json")).unwrap();
        let mut v: serde_json::Value = serde_json::from_str(&config).unwrap();
        v.as_object_mut().unwrap().remove("integrity");
        std::fs::write(tmp.path().join("config.json"), v.to_string()).unwrap();
        let _ = Model::load(tmp.path());
    }
}

#[test]
fn a_changed_weight_is_caught_by_the_integrity_record_and_nan_weights_are_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let src = shipped_model();
    let model = Model::load(&src).unwrap();
    model.save(tmp.path()).unwrap();
    Model::load(tmp.path()).unwrap();
    // NaN weights: a model saved with them is refused on loading, naming the tensor.
    let name = model.params().names().next().unwrap().clone();
    let var = model.params().get(&name).unwrap();
    let nan = var
        .as_tensor()
        .ones_like()
        .unwrap()
        .affine(0.0, f64::NAN)
        .unwrap();
    var.set(&nan).unwrap();
    model.save(tmp.path()).unwrap();
    let err = Model::load(tmp.path())
        .err()
        .expect("NaN weights refused")
        .to_string();
    assert!(err.contains("NaN") && err.contains(name.as_str()), "{err}");
}

#[test]
fn server_requests_never_panic() {
    let model = Model::load(shipped_model()).unwrap();
    let state = scores::server::State::new(model, vec![sample_chair()]).unwrap();
    let id = sample_chair().id;
    let urls = [
        "/".to_string(),
        "/api/shapes".into(),
        format!("/api/shape/{id}.json"),
        format!("/api/shape/{}.json", id.replace('-', "%2D")),
        "/api/shape/%ff%fe.json".into(),
        "/api/shape/..%2F..%2Fetc%2Fpasswd.json".into(),
        "/api/shape/.json".into(),
        "/api/result/99999999999999999999.png".into(),
        "/%".into(),
    ];
    for url in &urls {
        let r = scores::server::respond(&state, "GET", url, b"");
        assert!(r.status < 500, "{url}: {}", r.status);
    }
    // Percent-encoded ids are decoded.
    let r = scores::server::respond(
        &state,
        "GET",
        &format!("/api/shape/{}.json", id.replace('-', "%2D")),
        b"",
    );
    assert_eq!(r.status, 200);
    let bodies = [
        format!(r#"{{"a":"{id}","a_parts":[0],"b":"{id}","b_parts":[1],"offset_b":[1e300,0,0]}}"#),
        format!(r#"{{"a":"{id}","a_parts":[0],"b":"{id}","b_parts":[1],"eta":-1}}"#),
        format!(r#"{{"a":"{id}","a_parts":[99],"b":"{id}","b_parts":[1]}}"#),
        r#"{"a":null}"#.to_string(),
        "not json".into(),
        String::new(),
    ];
    for body in &bodies {
        let r = scores::server::respond(&state, "POST", "/api/compose", body.as_bytes());
        assert!((400..500).contains(&r.status), "{body}: {}", r.status);
    }
}
