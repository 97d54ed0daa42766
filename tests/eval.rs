//! `scores eval` on the shapes a StructMerge run saved reproduces the run's own numbers, and
//! bad inputs get clear errors. Needs the shared GRASS chairs (fails without them unless
//! SCORES_SKIP_DATA_TESTS is set).

use scores::bench::eval::{evaluate, EvalOptions};
use scores::bench::suite::{run_suite, Experiment, SuiteModels, SuiteOptions};
use scores::io::{grass, ImportOptions};
use scores::model::Model;
use std::path::Path;
use std::process::Command;

fn scores(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_scores"))
        .args(args)
        .output()
        .expect("runs scores")
}

fn summary_value(rows: &serde_json::Value, method: &str, x: f64, field: &str) -> f64 {
    let row = rows
        .as_array()
        .unwrap()
        .iter()
        .find(|r| r["method"] == method && r["x"].as_f64() == Some(x))
        .unwrap_or_else(|| panic!("no summary row for {method} at {x}"));
    row[field].as_f64().unwrap_or(f64::NAN)
}

#[test]
fn eval_of_saved_structmerge_outputs_reproduces_the_tables() {
    let Some(op) = scores::shared_data_for_test(&format!("grass-chairs/{}", grass::OP_FILE)) else {
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("grass");
    grass::import(op.parent().unwrap(), &data, &ImportOptions::default()).unwrap();
    let model = Model::open(Path::new("chair")).unwrap();
    let out = tmp.path().join("suite");
    let opts = SuiteOptions {
        experiments: vec![Experiment::Noise],
        shapes: 4,
        cases: 1,
        iterations: 5,
        save_shapes: true,
        ..SuiteOptions::default()
    };
    let models = SuiteModels {
        name: "chair".into(),
        full: &model,
        ablations: &[],
        global: None,
    };
    run_suite(&data, &models, &opts, &out).unwrap();
    let rows: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("noise.json")).unwrap()).unwrap();
    let shapes = out.join("shapes").join("noise");
    for (method, folder) in [("input", "input"), ("SCORES", "scores")] {
        for x in [0.0, 0.05, 0.2] {
            let pred = shapes.join(folder).join(format!("x{x}"));
            let report = evaluate(&pred, &shapes.join("truth"), &EvalOptions::default()).unwrap();
            let s = &report.summary;
            assert_eq!(s.pairs, 4, "{method} at {x}");
            assert!(s.unpaired_predictions.is_empty());
            for (field, ours) in [
                ("output_error", s.merge_error),
                ("scd", s.scd),
                ("box_chamfer", s.box_chamfer),
                ("part_accuracy", s.part_accuracy),
                ("connectivity_accuracy", s.connectivity_accuracy),
            ] {
                let bench = summary_value(&rows, method, x, field);
                assert!(
                    (bench - ours).abs() <= 1e-12 * bench.abs().max(1.0),
                    "{method} at noise {x}: {field} is {bench} in the bench, {ours} from eval"
                );
            }
        }
    }
    // Composition brings the two groups back together: closer to the truth on every measure
    // the bench reports at no noise (groups 0.2 of the diagonal apart).
    let input_scd = summary_value(&rows, "input", 0.0, "scd");
    let scores_scd = summary_value(&rows, "SCORES", 0.0, "scd");
    assert!(scores_scd < input_scd, "SCD {scores_scd} vs input {input_scd}");

    // The CLI prints the same means and writes its tables atomically.
    let pred = shapes.join("scores").join("x0.05");
    let eval_out = tmp.path().join("eval");
    let o = scores(&[
        "eval",
        "--pred",
        pred.to_str().unwrap(),
        "--truth",
        shapes.join("truth").to_str().unwrap(),
        "-o",
        eval_out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = String::from_utf8_lossy(&o.stdout);
    let merge = summary_value(&rows, "SCORES", 0.05, "output_error");
    assert!(text.contains(&format!("merge error {merge:.4}")), "{text}");
    for f in ["eval.csv", "eval.json", "eval.png"] {
        assert!(eval_out.join(f).is_file(), "{f} missing");
    }
    let csv = std::fs::read_to_string(eval_out.join("eval.csv")).unwrap();
    assert_eq!(csv.lines().count(), 5, "{csv}");
    // A second run into the same folder needs --force.
    let again = scores(&[
        "eval",
        "--pred",
        pred.to_str().unwrap(),
        "--truth",
        shapes.join("truth").to_str().unwrap(),
        "-o",
        eval_out.to_str().unwrap(),
    ]);
    assert!(!again.status.success());
    assert!(String::from_utf8_lossy(&again.stderr).contains("--force"));
}

#[test]
fn eval_refuses_bad_inputs_with_clear_messages() {
    let tmp = tempfile::tempdir().unwrap();
    let missing = tmp.path().join("nothing");
    let o = scores(&[
        "eval",
        "--pred",
        missing.to_str().unwrap(),
        "--truth",
        missing.to_str().unwrap(),
    ]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("nothing") && err.contains("does not exist"), "{err}");

    let o = scores(&["eval", "--pred", ".", "--truth", ".", "--part-threshold=-1"]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("--part-threshold"), "{err}");

    // Shapes that cannot be paired: different names and no provenance.
    let a = tmp.path().join("a");
    let b = tmp.path().join("b");
    std::fs::create_dir_all(&a).unwrap();
    std::fs::create_dir_all(&b).unwrap();
    let shape = scores::structure::synthetic::chair(false).to_shape("one");
    for (dir, name) in [(&a, "one"), (&a, "two"), (&b, "three"), (&b, "four")] {
        let mut s = shape.clone();
        s.id = name.into();
        scores::io::save_shape(&s, dir.join(format!("{name}.json"))).unwrap();
    }
    let o = scores(&[
        "eval",
        "--pred",
        a.to_str().unwrap(),
        "--truth",
        b.to_str().unwrap(),
    ]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("no prediction could be paired"), "{err}");
}
