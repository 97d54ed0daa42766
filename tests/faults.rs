//! Faults a user meets: commands killed at random moments, crafted shape files, outputs that
//! already exist. Nothing may look finished unless it is, nothing may panic, hang or allocate
//! without bound, and nothing the user gave may be overwritten.

use scores::io::{save_shape, DatasetIndex};
use scores::render::sample_chair;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_scores"))
}

fn run(dir: &Path, args: &[&str]) -> Output {
    bin().args(args).current_dir(dir).output().unwrap()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn model_dir() -> String {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("models/chair")
        .display()
        .to_string()
}

/// Starts `args`, kills it after `delay`, and waits for it.
fn run_killed(dir: &Path, args: &[&str], delay: Duration) {
    let mut child = bin()
        .args(args)
        .current_dir(dir)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    std::thread::sleep(delay);
    let _ = child.kill();
    let _ = child.wait();
}

/// Visible entries of a folder (staging leftovers are hidden and never read).
fn visible(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| !n.starts_with('.'))
        .collect();
    v.sort();
    v
}

/// Delays spread over a command's run time (deterministic, so failures reproduce).
fn delays(total_ms: u64, n: u64) -> Vec<Duration> {
    (0..n)
        .map(|k| Duration::from_millis(total_ms * (2 * k + 1) / (2 * n)))
        .collect()
}

/// How long a command takes here (so kills land inside it on slow and fast machines).
fn timed(dir: &Path, args: &[&str]) -> (Output, u64) {
    let t = Instant::now();
    let o = run(dir, args);
    (o, t.elapsed().as_millis() as u64)
}

#[test]
fn a_killed_compose_never_leaves_a_folder_that_looks_finished() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    save_shape(&sample_chair(), dir.join("chair.json")).unwrap();
    let model = model_dir();
    let args = |out: &str| -> Vec<String> {
        [
            "compose",
            "--model",
            &model,
            "--source",
            "chair.json",
            "--source",
            "chair.json",
            "--any-category",
            "-o",
            out,
        ]
        .iter()
        .map(|s| s.to_string())
        .collect()
    };
    let probe = args("probe");
    let probe: Vec<&str> = probe.iter().map(String::as_str).collect();
    let (o, ms) = timed(dir, &probe);
    assert!(o.status.success(), "{}", stderr(&o));
    let finished = visible(&dir.join("probe"));
    assert!(finished.contains(&"report.json".to_string()), "{finished:?}");
    for (k, delay) in delays(ms.max(20), 12).into_iter().enumerate() {
        let out = format!("run{k}");
        let a = args(&out);
        let a: Vec<&str> = a.iter().map(String::as_str).collect();
        run_killed(dir, &a, delay);
        let path = dir.join(&out);
        if path.exists() {
            assert_eq!(
                visible(&path),
                finished,
                "kill after {delay:?} left a partial folder"
            );
            assert!(path.join(".scores-complete").exists());
        }
        // Whatever the kill left, the command runs again (with --force over a result).
        let mut again = a.clone();
        again.push("--force");
        let o = run(dir, &again);
        assert!(o.status.success(), "after a kill at {delay:?}: {}", stderr(&o));
    }
    // --force replaces a result whole: a file of the old run does not survive.
    std::fs::write(dir.join("probe/stale.png"), b"old").unwrap();
    let mut again = probe.clone();
    again.push("--force");
    let o = run(dir, &again);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(visible(&dir.join("probe")), finished);
    // A folder of the user's own files is never replaced, even with --force.
    std::fs::create_dir_all(dir.join("mine")).unwrap();
    std::fs::write(dir.join("mine/notes.txt"), b"keep").unwrap();
    let mine = args("mine");
    let mut mine: Vec<&str> = mine.iter().map(String::as_str).collect();
    mine.push("--force");
    let o = run(dir, &mine);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("not written by scores"), "{}", stderr(&o));
    assert_eq!(std::fs::read(dir.join("mine/notes.txt")).unwrap(), b"keep");
}

#[test]
fn compose_never_writes_over_its_inputs() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    std::fs::create_dir_all(dir.join("P")).unwrap();
    save_shape(&sample_chair(), dir.join("P/chair.json")).unwrap();
    let before = std::fs::read(dir.join("P/chair.json")).unwrap();
    let model = model_dir();
    let o = run(
        dir,
        &[
            "compose",
            "--model",
            &model,
            "--source",
            "P/chair.json",
            "--any-category",
            "-o",
            "P",
            "--force",
        ],
    );
    assert!(!o.status.success());
    assert!(stderr(&o).contains("holds the input"), "{}", stderr(&o));
    assert_eq!(std::fs::read(dir.join("P/chair.json")).unwrap(), before);
    // Out-of-range values are refused before anything is written.
    let o = run(
        dir,
        &[
            "compose",
            "--model",
            &model,
            "--source",
            "P/chair.json",
            "--any-category",
            "--offset",
            "a=1e300,0,0",
            "-o",
            "far",
        ],
    );
    assert!(!o.status.success());
    assert!(stderr(&o).contains("--offset"), "{}", stderr(&o));
    assert!(!dir.join("far").exists());
    let o = run(
        dir,
        &[
            "compose",
            "--model",
            &model,
            "--source",
            "P/chair.json",
            "--any-category",
            "--rounds",
            "1000000",
            "-o",
            "many",
        ],
    );
    assert!(!o.status.success());
    assert!(stderr(&o).contains("rounds"), "{}", stderr(&o));
}

/// A folder of `n` segmented OBJ files, each a row of `parts` cubes.
fn obj_folder(dir: &Path, n: usize, parts: usize) -> PathBuf {
    let d = dir.join("objs");
    std::fs::create_dir_all(&d).unwrap();
    for s in 0..n {
        let mut text = String::new();
        for k in 0..parts {
            text.push_str(&format!("g part{k}\n"));
            let (x, h) = (k as f64, 0.5 + 0.01 * ((s * 7 + k) % 13) as f64);
            for (dx, dy, dz) in [
                (0., 0., 0.),
                (0.9, 0., 0.),
                (0., h, 0.),
                (0.9, h, 0.),
                (0., 0., 0.9),
                (0.9, 0., 0.9),
                (0., h, 0.9),
                (0.9, h, 0.9),
            ] {
                text.push_str(&format!("v {} {} {}\n", x + dx, dy, dz));
            }
            let b = 8 * k;
            for f in [
                [1, 3, 4, 2],
                [5, 6, 8, 7],
                [1, 2, 6, 5],
                [3, 7, 8, 4],
                [1, 5, 7, 3],
                [2, 4, 8, 6],
            ] {
                text.push_str(&format!(
                    "f {} {} {} {}\n",
                    b + f[0],
                    b + f[1],
                    b + f[2],
                    b + f[3]
                ));
            }
        }
        std::fs::write(d.join(format!("shape{s:03}.obj")), text).unwrap();
    }
    d
}

#[test]
fn a_killed_import_leaves_the_old_dataset_or_none() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    let objs = obj_folder(dir, 150, 6);
    let objs = objs.display().to_string();
    let (o, ms) = timed(dir, &["import", "obj", &objs, "-o", "ds"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let whole = DatasetIndex::load(dir.join("ds")).unwrap();
    assert_eq!(whole.shapes.len(), 150);
    for delay in delays(ms.max(20), 8) {
        // A fresh import killed: no folder, or a complete one.
        let _ = std::fs::remove_dir_all(dir.join("fresh"));
        run_killed(dir, &["import", "obj", &objs, "-o", "fresh"], delay);
        if dir.join("fresh").exists() {
            assert_eq!(DatasetIndex::load(dir.join("fresh")).unwrap().shapes.len(), 150);
        }
        let o = run(dir, &["import", "obj", &objs, "-o", "fresh", "--force"]);
        assert!(o.status.success(), "after a kill at {delay:?}: {}", stderr(&o));
        // A re-import over a good dataset killed: the old dataset stays whole.
        run_killed(dir, &["import", "obj", &objs, "-o", "ds", "--force"], delay);
        let idx = DatasetIndex::load(dir.join("ds")).unwrap();
        assert_eq!(idx.shapes.len(), 150, "kill at {delay:?}");
        for e in &idx.shapes {
            assert!(dir.join("ds").join(&e.file).exists(), "{} missing", e.file);
        }
    }
    // A half-written dataset of an older release (shapes, no index) can be replaced.
    std::fs::create_dir_all(dir.join("half/shapes")).unwrap();
    std::fs::write(dir.join("half/shapes/x.json"), b"{}").unwrap();
    let o = run(dir, &["import", "obj", &objs, "-o", "half", "--force"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(!dir.join("half/shapes/x.json").exists(), "orphan shape file left");
}

#[test]
fn a_killed_training_resumes_without_repeating_an_epoch() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    let objs = obj_folder(dir, 24, 5);
    let o = run(dir, &["import", "obj", &objs.display().to_string(), "-o", "ds"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let train_to = |out: &'static str| {
        vec![
            "train",
            "--data",
            "ds",
            "--out",
            out,
            "--feature",
            "8",
            "--hidden",
            "16",
            "--codebook",
            "8",
            "--epochs-vqvae",
            "6",
            "--epochs-denoise",
            "4",
            "--epochs-synth",
            "3",
            "--epochs-fix",
            "0",
            "--batch",
            "4",
            "--samples-per-shape",
            "1",
        ]
    };
    let train = train_to("m");
    let (o, ms) = timed(dir, &train_to("probe"));
    assert!(o.status.success(), "{}", stderr(&o));
    let epochs = 6 + 4 + 3;
    let rows = |m: &str| {
        std::fs::read_to_string(dir.join(m).join("log.csv"))
            .unwrap()
            .lines()
            .count()
            - 1
    };
    assert_eq!(rows("probe"), epochs);
    let mut resumed = false;
    for delay in delays(ms.max(50), 6) {
        run_killed(dir, &train, delay);
        if !dir.join("m").exists() {
            continue;
        }
        let done = dir.join("m/config.json").exists()
            && scores::model::Model::integrity(dir.join("m"))
                .unwrap()
                .is_some_and(|i| i.finished);
        if done {
            break;
        }
        // An unfinished model is never taken for a finished one.
        if dir.join("m/config.json").exists() {
            assert!(scores::model::Model::load(dir.join("m")).is_err());
        }
        resumed = true;
    }
    let o = run(dir, &[&train[..], &["--resume"]].concat());
    assert!(o.status.success() || resumed, "{}", stderr(&o));
    if !o.status.success() {
        // Nothing was left to resume: the run had not started its first epoch.
        let o = run(dir, &[&train[..], &["--force"]].concat());
        assert!(o.status.success(), "{}", stderr(&o));
    }
    assert!(scores::model::Model::load(dir.join("m")).is_ok());
    assert_eq!(rows("m"), epochs, "an epoch was trained twice or lost");
    // A finished model is not replaced without --force.
    let o = run(dir, &[&train[..], &["--stage", "denoise"]].concat());
    assert!(!o.status.success());
    assert!(stderr(&o).contains("--force"), "{}", stderr(&o));
}

/// A shape file text with `parts` unit boxes side by side and the given hierarchy JSON.
fn shape_text(parts: usize, hierarchy: &str) -> String {
    let boxes: Vec<String> = (0..parts)
        .map(|i| {
            format!(
                r#"{{"obb":{{"center":[{},0,0],"lengths":[0.5,0.5,0.5],"axis1":[1,0,0],"axis2":[0,1,0]}}}}"#,
                i as f64
            )
        })
        .collect();
    format!(
        r#"{{"format":"scores-shape","version":1,"id":"x","parts":[{}]{}}}"#,
        boxes.join(","),
        hierarchy
    )
}

/// Nested translation groups `depth` deep over one leaf, `count` instances each.
fn nested_symmetry(depth: usize, count: u32) -> String {
    let mut nodes = vec![r#"{"type":"leaf","part":0}"#.to_string()];
    for d in 0..depth {
        nodes.push(format!(
            r#"{{"type":"sym","child":{d},"symmetry":{{"type":"translate","displacement":[0,{step},0],"count":{count}}}}}"#,
            step = 1.5f64.powi(d as i32 + 1)
        ));
    }
    format!(r#","hierarchy":{{"root":{depth},"nodes":[{}]}}"#, nodes.join(","))
}

/// A chain of adjacency nodes `depth` deep.
fn deep_chain(depth: usize) -> String {
    let mut nodes = vec![r#"{"type":"leaf","part":0}"#.to_string()];
    let mut prev = 0;
    for d in 0..depth {
        nodes.push(format!(r#"{{"type":"leaf","part":{}}}"#, d + 1));
        let leaf = nodes.len() - 1;
        nodes.push(format!(r#"{{"type":"adj","left":{prev},"right":{leaf}}}"#));
        prev = nodes.len() - 1;
    }
    format!(r#","hierarchy":{{"root":{prev},"nodes":[{}]}}"#, nodes.join(","))
}

#[test]
fn crafted_shape_files_fail_cleanly_and_fast() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    let huge = r#"{"format":"scores-shape","version":1,"id":"x","parts":[{"obb":{"center":[0,0,0],"lengths":[1e200,1,1],"axis1":[1,0,0],"axis2":[0,1,0]}},{"obb":{"center":[2,0,0],"lengths":[1,1,1],"axis1":[1,0,0],"axis2":[0,1,0]}}]}"#;
    let outside = r#"{"format":"scores-shape","version":1,"id":"x","parts":[{"obb":{"center":[0,0,0],"lengths":[1,1,1],"axis1":[1,0,0],"axis2":[0,1,0]},"mesh":"../../etc/passwd"}]}"#;
    let absolute = r#"{"format":"scores-shape","version":1,"id":"x","parts":[{"obb":{"center":[0,0,0],"lengths":[1,1,1],"axis1":[1,0,0],"axis2":[0,1,0]},"mesh":"/etc/passwd"}]}"#;
    let cases: Vec<(&str, String, &str)> = vec![
        ("nested5", shape_text(1, &nested_symmetry(5, 2)), "nests groups"),
        (
            "nested5x64",
            shape_text(1, &nested_symmetry(5, 64)),
            "places more than",
        ),
        (
            "nested3",
            shape_text(1, &nested_symmetry(3, 64)),
            "places more than",
        ),
        ("chain", shape_text(5_001, &deep_chain(5_000)), "levels deep"),
        ("many", shape_text(50_001, &deep_chain(50_000)), "at most 20000"),
        ("huge", huge.to_string(), "exceeds"),
        ("outside", outside.to_string(), "inside the shape file's folder"),
        ("absolute", absolute.to_string(), "inside the shape file's folder"),
    ];
    let model = model_dir();
    for (name, text, expect) in &cases {
        let file = format!("{name}.json");
        std::fs::write(dir.join(&file), text).unwrap();
        let commands: Vec<Vec<&str>> = vec![
            vec!["info", &file],
            vec!["render", &file, "-o", "x.png"],
            vec!["export", &file, "-o", "x.glb"],
            vec![
                "compose",
                "--model",
                &model,
                "--source",
                &file,
                "--source",
                &file,
                "--any-category",
                "-o",
                "c",
            ],
        ];
        for args in commands {
            let t = Instant::now();
            let o = run(dir, &args);
            let secs = t.elapsed().as_secs_f64();
            let err = stderr(&o);
            assert_eq!(o.status.code(), Some(1), "{name} {args:?}: {err}");
            assert!(err.contains(expect), "{name} {args:?}: {err}");
            assert!(!err.contains("panicked"), "{name} {args:?}: {err}");
            assert!(
                !err.contains("root:"),
                "{name}: a system file's content was printed: {err}"
            );
            assert!(secs < 30.0, "{name} {args:?} took {secs:.1} s");
        }
    }
}

#[test]
fn io_errors_are_printed_once_and_name_the_file() {
    let tmp = tempfile::tempdir().unwrap();
    let o = run(tmp.path(), &["info", "missing.json"]);
    let err = stderr(&o);
    assert!(err.contains("missing.json"), "{err}");
    assert_eq!(err.matches("os error 2").count(), 1, "{err}");
    let o = run(
        tmp.path(),
        &["compose", "--model", "nowhere", "--source", "a.json", "-o", "o"],
    );
    let err = stderr(&o);
    assert_eq!(err.matches("os error 2").count(), 1, "{err}");
}

#[test]
fn outputs_are_not_overwritten_without_force() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    save_shape(&sample_chair(), dir.join("chair.json")).unwrap();
    // An unrelated .mtl beside the OBJ output is not replaced.
    std::fs::write(dir.join("x.mtl"), b"mine").unwrap();
    let o = run(dir, &["export", "chair.json", "-o", "x.obj"]);
    assert!(!o.status.success());
    assert!(
        stderr(&o).contains("x.mtl") && stderr(&o).contains("--force"),
        "{}",
        stderr(&o)
    );
    assert_eq!(std::fs::read(dir.join("x.mtl")).unwrap(), b"mine");
    assert!(!dir.join("x.obj").exists());
    let o = run(dir, &["export", "chair.json", "-o", "x.obj", "--force"]);
    assert!(o.status.success(), "{}", stderr(&o));
    // Pictures likewise.
    let o = run(dir, &["render", "chair.json", "-o", "c.png"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let o = run(dir, &["render", "chair.json", "-o", "c.png"]);
    assert!(
        !o.status.success() && stderr(&o).contains("--force"),
        "{}",
        stderr(&o)
    );
    let o = run(dir, &["render", "chair.json", "-o", "c.png", "--azimuth", "nan"]);
    assert!(
        !o.status.success() && stderr(&o).contains("--azimuth"),
        "{}",
        stderr(&o)
    );
}

#[test]
fn bad_values_are_refused_before_anything_is_written() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    let model = model_dir();
    // A scan point beyond the coordinate limit: no folder with null coordinates.
    std::fs::write(dir.join("scan.txt"), "0 0 0 1\n1e308 0 0 1\n0 1 0 1\n0 0 1 1\n").unwrap();
    let o = run(
        dir,
        &["complete", "--scan", "scan.txt", "--model", &model, "-o", "s"],
    );
    assert!(!o.status.success());
    assert!(stderr(&o).contains("scan.txt:2"), "{}", stderr(&o));
    assert!(!dir.join("s").exists());
    // A part list that is not one names the fix, not a missing file.
    save_shape(&sample_chair(), dir.join("a.json")).unwrap();
    let o = run(
        dir,
        &["compose", "--model", &model, "--source", "a.json:abc", "-o", "c"],
    );
    assert!(!o.status.success());
    assert!(
        stderr(&o).contains("not a list of part indices"),
        "{}",
        stderr(&o)
    );
    // Training options: nothing to train.
    let o = run(
        dir,
        &[
            "train",
            "--data",
            "nowhere",
            "--out",
            "m",
            "--epochs-vqvae",
            "0",
            "--epochs-denoise",
            "0",
            "--epochs-synth",
            "0",
            "--epochs-fix",
            "0",
        ],
    );
    assert!(!o.status.success());
    assert!(stderr(&o).contains("nothing to train"), "{}", stderr(&o));
    // Shape ids that would name files outside the dataset are replaced on import.
    std::fs::create_dir_all(dir.join("objs")).unwrap();
    std::fs::write(
        dir.join("objs/..obj"),
        "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 2 3\nf 1 2 4\nf 1 3 4\nf 2 3 4\n",
    )
    .unwrap();
    let o = run(dir, &["import", "obj", "objs", "-o", "ds"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let idx = DatasetIndex::load(dir.join("ds")).unwrap();
    assert_eq!(idx.shapes[0].id, "_.");
    assert!(dir.join("ds/shapes/_..json").exists());
}
