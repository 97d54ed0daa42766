//! The models inside the binary: `--model chair` from any folder, `scores models`, and sources
//! without a category composing with any model.

use scores::model::shipped::SHIPPED;
use scores::model::Model;
use scores::structure::synthetic::chair;
use std::path::Path;
use std::process::Command;

fn scores() -> Command {
    Command::new(env!("CARGO_BIN_EXE_scores"))
}

#[test]
fn shipped_models_are_the_checkout_models() {
    let shape = chair(true).to_shape("c");
    let boxes = shape.boxes();
    let h = std::slice::from_ref(shape.hierarchy.as_ref().unwrap());
    for m in SHIPPED {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("models").join(m.name);
        let from_folder = Model::load(&dir).unwrap();
        let inside = Model::load_shipped(m.name).unwrap();
        assert_eq!(inside.config.category.as_deref(), Some(m.category), "{}", m.name);
        assert_eq!(
            from_folder.vq_errors(&boxes, h).unwrap(),
            inside.vq_errors(&boxes, h).unwrap(),
            "{}",
            m.name
        );
    }
    // A name, a checkout path from elsewhere, and a folder all open.
    assert!(Model::open("chair").is_ok());
    assert!(Model::open("/nowhere/models/partnet-table").is_ok());
    assert!(Model::open(Path::new(env!("CARGO_MANIFEST_DIR")).join("models/chair")).is_ok());
    let e = Model::open("sofa").err().unwrap().to_string();
    assert!(e.contains("sofa") && e.contains("partnet-storage"), "{e}");
}

#[test]
fn compose_runs_from_any_folder_and_takes_sources_without_a_category() {
    let tmp = tempfile::tempdir().unwrap();
    let (a, b) = (chair(true).to_shape("a"), chair(false).to_shape("b"));
    let mut no_category = a.clone();
    no_category.category = None;
    scores::io::save_shape(&no_category, tmp.path().join("a.json")).unwrap();
    scores::io::save_shape(&b, tmp.path().join("b.json")).unwrap();
    let mut table = b.clone();
    table.category = Some("table".into());
    scores::io::save_shape(&table, tmp.path().join("t.json")).unwrap();
    let mut unknown = b.clone();
    unknown.category = Some("unknown".into());
    scores::io::save_shape(&unknown, tmp.path().join("u.json")).unwrap();

    // From a folder without models/, with the default model.
    let run = |sources: &[&str], out: &str, extra: &[&str]| {
        let mut c = scores();
        c.current_dir(tmp.path()).arg("compose").arg("--no-pictures");
        for s in sources {
            c.arg("--source").arg(s);
        }
        c.arg("-o").arg(out).args(extra);
        c.output().unwrap()
    };
    let o = run(&["a.json:0,1", "u.json:2,3,4,5"], "out1", &[]);
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(stdout.contains("note: source a has no category"), "{stdout}");
    assert!(stdout.contains("note: source b has no category"), "{stdout}");
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(tmp.path().join("out1/report.json")).unwrap()).unwrap();
    assert_eq!(report["notes"].as_array().unwrap().len(), 2);

    // One source of the model's category: fine. Only other known categories: refused, naming
    // them and the fix.
    let o = run(&["b.json:0,1", "t.json:2,3,4,5"], "out2", &[]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let o = run(&["t.json:0,1", "t.json:2,3,4,5"], "out3", &[]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success());
    assert!(
        err.contains("trained on chair shapes") && err.contains("table shapes"),
        "{err}"
    );
    assert!(
        err.contains("--any-category") && err.contains("use a table model"),
        "{err}"
    );
    assert!(!tmp.path().join("out3").exists());
    let o = run(&["t.json:0,1", "t.json:2,3,4,5"], "out4", &["--any-category"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let o = run(
        &["t.json:0,1", "t.json:2,3,4,5"],
        "out5",
        &["--model", "partnet-table"],
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

#[test]
fn scores_models_lists_the_shipped_models() {
    let o = scores().arg("models").arg("--json").output().unwrap();
    assert!(o.status.success());
    let rows: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let names: Vec<&str> = rows
        .as_array()
        .unwrap()
        .iter()
        .map(|r| r["name"].as_str().unwrap())
        .collect();
    assert_eq!(
        names,
        ["chair", "partnet-chair", "partnet-table", "partnet-storage"]
    );
    assert!(rows[0]["auc_root"].as_f64().unwrap() > 0.9);
    assert!(rows[1]["trained_on"].as_str().unwrap().contains("PartNet"));
}
