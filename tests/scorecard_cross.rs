//! Cross-shape merges end to end: pair picking, composition (a stand-in model and the trained
//! chair model), scorecards, CSV, summary and pictures.

use scores::bench::cross::{
    pick_pairs, picture_grid, run_pairs, summarize, summary_chart, to_csv, CrossOptions, PairOutcome,
};
use scores::bench::scorecard::Scorecard;
use scores::compose::optimize::ComposeOptions;
use scores::compose::standin::Uniform;
use scores::model::Model;
use scores::structure::builder::{build_hierarchy, BuildOptions};
use scores::structure::synthetic::random_chair;
use scores::structure::{Part, Shape};
use std::sync::atomic::{AtomicUsize, Ordering};

fn chairs(n: u64) -> Vec<Shape> {
    (0..n)
        .map(|i| {
            let c = random_chair(100 + i);
            let h = build_hierarchy(&c.boxes, &BuildOptions::default());
            let parts = c.boxes.iter().map(|b| Part::from_obb(*b)).collect();
            let mut s = Shape::new(format!("chair{i}"), parts, Some(h));
            s.category = Some("chair".into());
            s
        })
        .collect()
}

/// A model that finds every structure perfect and changes nothing.
const STILL: Uniform = Uniform::STILL;

#[test]
fn a_model_that_changes_nothing_leaves_every_score_unchanged() {
    let shapes = chairs(5);
    // Without attachment nothing but the model could move a part.
    let opts = CrossOptions {
        pairs: 6,
        seed: 9,
        compose: ComposeOptions {
            eta_threshold: 1.0,
            ..Default::default()
        },
        attach: false,
        ..Default::default()
    };
    let pairs = pick_pairs(&shapes, &opts);
    assert_eq!(pairs.len(), 6);
    let count = AtomicUsize::new(0);
    let out = run_pairs(&STILL, &shapes, &pairs, &opts, &|| {
        count.fetch_add(1, Ordering::Relaxed);
    });
    assert_eq!(count.load(Ordering::Relaxed), 6);
    let ok: Vec<PairOutcome> = out.into_iter().map(|r| r.unwrap()).collect();
    for (o, p) in ok.iter().zip(&pairs) {
        assert_eq!(o.input.parts.len(), p.upper.len() + p.lower.len());
        assert_eq!(o.result.input, Scorecard::of(&o.input, &opts.scorecard).unwrap());
        assert_eq!(o.result.part_shift, 0.0);
        assert_eq!(o.result.shape_a, shapes[p.a].id);
    }
    let results: Vec<_> = ok.iter().map(|o| o.result.clone()).collect();
    let s = summarize(&results, &[], 0, &opts, 1.0);
    for m in &s.measures {
        assert_eq!(m.unchanged, 1.0, "{}", m.name);
        assert!((m.mean_input - m.mean_output).abs() < 1e-9, "{}", m.name);
        assert!(m.mean_sources.is_nan());
    }
    let csv = to_csv(&results);
    assert_eq!(csv.lines().count(), 7);
    let cols = csv.lines().next().unwrap().split(',').count();
    assert!(csv.lines().all(|l| l.split(',').count() == cols));
}

#[test]
fn attaching_the_sources_alone_closes_their_seams() {
    let shapes = chairs(8);
    let opts = CrossOptions {
        pairs: 12,
        seed: 3,
        compose: ComposeOptions {
            eta_threshold: 1.0,
            ..Default::default()
        },
        ..Default::default()
    };
    let pairs = pick_pairs(&shapes, &opts);
    let out: Vec<PairOutcome> = run_pairs(&STILL, &shapes, &pairs, &opts, &|| {})
        .into_iter()
        .map(|r| r.unwrap())
        .collect();
    // The seams close (some synthetic swivel bases float within their own source, which no
    // placement of the sources can fix); nothing floats that did not before.
    let mean = |f: &dyn Fn(&PairOutcome) -> f64| out.iter().map(f).sum::<f64>() / out.len() as f64;
    let (before, after) = (
        mean(&|o| o.result.seam_gap_before),
        mean(&|o| o.result.seam_gap_after),
    );
    assert!(
        before > 0.05 && after < 0.8 * before,
        "seam gap {before} -> {after}"
    );
    for o in &out {
        assert!(
            o.result.output.floating_boxes <= o.result.input.floating_boxes,
            "pair {}",
            o.result.pair
        );
    }
    // The model changes nothing: every move is the attachment's, part counts stay.
    for o in &out {
        assert_eq!(o.output.parts.len(), o.input.parts.len());
    }
    assert!(out.iter().any(|o| o.result.part_shift > 0.0));
}

#[test]
fn cross_merges_with_the_trained_chair_model() {
    let model_dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("models/chair");
    let model = Model::load(&model_dir).unwrap();
    let shapes = chairs(6);
    let opts = CrossOptions {
        pairs: 4,
        seed: 1,
        ..Default::default()
    };
    let pairs = pick_pairs(&shapes, &opts);
    let out = run_pairs(&model, &shapes, &pairs, &opts, &|| {});
    let mut ok = Vec::new();
    for r in out {
        match r {
            Ok(o) => ok.push(o),
            // A failure must say which pair and sources it was.
            Err(e) => assert!(e.to_string().contains("pair "), "{e}"),
        }
    }
    assert!(!ok.is_empty());
    let sources: Vec<Scorecard> = shapes
        .iter()
        .map(|s| Scorecard::of(s, &opts.scorecard).unwrap())
        .collect();
    // Synthetic chairs stand (their arms hover beside the seat, so some have floating boxes).
    assert!(sources.iter().all(|c| c.stands), "{sources:?}");
    for o in &ok {
        assert_eq!(
            o.result.output,
            Scorecard::of(&o.output, &opts.scorecard).unwrap()
        );
        assert!(
            o.result.final_energy <= o.result.initial_energy + 1e-9 || o.result.added + o.result.removed > 0
        );
    }
    let results: Vec<_> = ok.iter().map(|o| o.result.clone()).collect();
    let s = summarize(&results, &sources, 4 - ok.len(), &opts, 1.0);
    for m in &s.measures {
        assert!(
            (m.improved + m.worse + m.unchanged - 1.0).abs() < 1e-12,
            "{}",
            m.name
        );
    }
    let stands = s.measures.iter().find(|m| m.name == "stands").unwrap();
    assert_eq!(stands.mean_sources, 1.0);
    let chart = summary_chart(&s).unwrap();
    assert_eq!((chart.width, chart.height), (1280, 840));
    let refs: Vec<&PairOutcome> = ok.iter().collect();
    let grid = picture_grid(&refs, 3).unwrap();
    assert_eq!(grid.width, 600 * refs.len().min(3) as u32);
    assert_eq!(grid.height, 520 * refs.len().div_ceil(3) as u32);
}

#[test]
fn bench_cross_cli_writes_its_results_and_keeps_earlier_ones() {
    use scores::io::dataset::DatasetWriter;
    use scores::io::Split;
    use std::process::Command;
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    let mut w = DatasetWriter::create(&data, "test", "synthetic", "all test", false).unwrap();
    for s in chairs(4) {
        w.add(&s, Split::Test).unwrap();
    }
    w.finish().unwrap();
    let out = tmp.path().join("out");
    let model = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("models/chair");
    let run = |extra: &[&str]| {
        Command::new(env!("CARGO_BIN_EXE_scores"))
            .args(["bench", "cross", "--pairs", "3", "--seed", "2", "--pictures", "2"])
            .arg("--data")
            .arg(&data)
            .arg("--model")
            .arg(&model)
            .arg("-o")
            .arg(&out)
            .args(extra)
            .output()
            .unwrap()
    };
    let r = run(&[]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    for f in [
        "pairs.csv",
        "sources.csv",
        "summary.json",
        "scorecard.png",
        "before_after.png",
    ] {
        assert!(out.join(f).is_file(), "{f}");
    }
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    let done = summary["pairs"].as_u64().unwrap() + summary["failed"].as_u64().unwrap();
    assert_eq!(done, 3);
    let csv = std::fs::read_to_string(out.join("pairs.csv")).unwrap();
    assert_eq!(csv.lines().count() as u64, 1 + summary["pairs"].as_u64().unwrap());
    assert_eq!(
        std::fs::read_to_string(out.join("sources.csv"))
            .unwrap()
            .lines()
            .count(),
        5
    );
    // A second run does not overwrite without --force; bad numbers are refused.
    let again = run(&[]);
    assert!(!again.status.success());
    assert!(String::from_utf8_lossy(&again.stderr).contains("--force"));
    assert_eq!(std::fs::read_to_string(out.join("pairs.csv")).unwrap(), csv);
    let bad = run(&["--force", "--contact-tolerance", "NaN"]);
    assert!(String::from_utf8_lossy(&bad.stderr).contains("--contact-tolerance"));
    assert!(run(&["--force"]).status.success());
}
