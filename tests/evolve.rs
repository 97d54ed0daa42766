//! `scores evolve` as a user runs it: a population grown from synthetic chairs with the shipped
//! model, written generation by generation, resumed, and protected from being overwritten.

use scores::io::dataset::{DatasetWriter, Split};
use scores::structure::builder::{build_hierarchy, BuildOptions};
use scores::structure::synthetic::random_chair;
use scores::structure::{Part, Shape};
use std::path::Path;
use std::process::{Command, Output};

fn scores(dir: &Path, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_scores"))
        .args(args)
        .current_dir(dir)
        .output()
        .unwrap()
}

fn dataset(dir: &Path) {
    let mut w = DatasetWriter::create(dir, "chairs", "synthetic", "all test", false).unwrap();
    for i in 0..6 {
        let boxes = random_chair(i).boxes;
        let h = build_hierarchy(&boxes, &BuildOptions::default());
        let mut s = Shape::new(
            format!("c{i}"),
            boxes.iter().map(|b| Part::from_obb(*b)).collect(),
            Some(h),
        );
        s.category = Some("chair".into());
        w.add(&s, Split::Test).unwrap();
    }
    w.finish().unwrap();
}

#[test]
fn evolve_writes_generations_resumes_and_refuses_to_overwrite() {
    let model = Path::new(env!("CARGO_MANIFEST_DIR")).join("models/chair");
    assert!(
        model.join("config.json").exists(),
        "no model at {}",
        model.display()
    );
    let tmp = tempfile::tempdir().unwrap();
    dataset(&tmp.path().join("data"));
    let model = model.to_str().unwrap();
    let base = [
        "evolve",
        "--data",
        "data",
        "--model",
        model,
        "--founders",
        "6",
        "--offspring",
        "6",
        "--iterations",
        "3",
        "--quantile",
        "1",
        "-o",
        "out",
    ];
    let o = scores(tmp.path(), &[&base[..], &["--generations", "1"]].concat());
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let read = |name: &str| std::fs::read_to_string(tmp.path().join("out").join(name)).unwrap();
    let pop: serde_json::Value = serde_json::from_str(&read("population.json")).unwrap();
    assert_eq!(pop["generations"], 1);
    let csv = read("attempts.csv");
    let first = csv.lines().count() - 1;
    assert!((6..=12).contains(&first), "{csv}");
    let kept = csv.lines().skip(1).filter(|l| l.contains(",true,")).count();
    assert_eq!(pop["members"].as_array().unwrap().len(), 6 + kept);
    if kept > 0 {
        assert!(tmp.path().join("out/gen_1.png").exists());
    }
    // Again without --resume: refused, nothing touched.
    let o = scores(tmp.path(), &[&base[..], &["--generations", "2"]].concat());
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("--resume"));
    assert_eq!(read("attempts.csv"), csv);
    // Resumed to two generations: the first generation's attempts are kept, more added.
    let o = scores(
        tmp.path(),
        &[&base[..], &["--generations", "2", "--resume"]].concat(),
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let pop: serde_json::Value = serde_json::from_str(&read("population.json")).unwrap();
    assert_eq!(pop["generations"], 2);
    let csv2 = read("attempts.csv");
    assert!(csv2.starts_with(&csv));
    assert!(csv2.lines().count() > csv.lines().count());
    // A bad dataset folder is named.
    let o = scores(
        tmp.path(),
        &["evolve", "--data", "nowhere", "--model", model, "-o", "out2"],
    );
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("nowhere"));
}
