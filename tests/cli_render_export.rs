//! `scores render` and `scores export` as a user runs them.

use scores::io::save_shape;
use scores::render::sample_chair;
use std::path::Path;
use std::process::{Command, Output};

fn scores(dir: &Path, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_scores"))
        .args(args)
        .current_dir(dir)
        .output()
        .unwrap()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn chair_dir() -> tempfile::TempDir {
    let dir = tempfile::tempdir().unwrap();
    save_shape(&sample_chair(), dir.path().join("chair.json")).unwrap();
    dir
}

fn png_size(path: &Path) -> (u32, u32) {
    let file = std::io::BufReader::new(std::fs::File::open(path).unwrap());
    let info = png::Decoder::new(file).read_info().unwrap();
    let i = info.info();
    (i.width, i.height)
}

#[test]
fn render_writes_a_picture_in_a_new_folder() {
    let dir = chair_dir();
    let args = [
        "render",
        "chair.json",
        "-o",
        "pics/new/chair.png",
        "--views",
        "3",
        "--size",
        "200x150",
        "--captions",
        "--color-by",
        "provenance",
        "--sources",
        "chair-b,chair-a",
    ];
    let o = scores(dir.path(), &args);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(png_size(&dir.path().join("pics/new/chair.png")), (600, 150));
    // Two shapes: two rows.
    let o = scores(
        dir.path(),
        &[
            "render",
            "chair.json",
            "chair.json",
            "-o",
            "two.png",
            "--size",
            "100x80",
        ],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(png_size(&dir.path().join("two.png")), (100, 160));
}

#[test]
fn render_refuses_to_overwrite_its_input_and_bad_arguments() {
    let dir = chair_dir();
    let json = std::fs::read(dir.path().join("chair.json")).unwrap();
    std::fs::write(dir.path().join("chair.png"), &json).unwrap();
    let o = scores(dir.path(), &["render", "chair.png", "-o", "./chair.png"]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("refusing to overwrite"), "{}", stderr(&o));
    assert_eq!(std::fs::read(dir.path().join("chair.png")).unwrap(), json);

    let o = scores(dir.path(), &["render", "chair.json", "-o", "chair.jpg"]);
    assert!(
        !o.status.success() && stderr(&o).contains(".png"),
        "{}",
        stderr(&o)
    );
    for bad in [["--size", "800"], ["--views", "5"], ["--front", "up"]] {
        let o = scores(
            dir.path(),
            &["render", "chair.json", "-o", "x.png", bad[0], bad[1]],
        );
        assert_eq!(o.status.code(), Some(2), "{bad:?}: {}", stderr(&o));
    }
    let o = scores(dir.path(), &["render", "missing.json", "-o", "x.png"]);
    assert!(!o.status.success() && stderr(&o).contains("missing.json"));
}

#[test]
fn render_names_a_missing_part_mesh() {
    let dir = tempfile::tempdir().unwrap();
    let mut chair = sample_chair();
    chair.parts[1].mesh = Some("meshes/back.obj".into());
    save_shape(&chair, dir.path().join("chair.json")).unwrap();
    let o = scores(dir.path(), &["render", "chair.json", "-o", "c.png"]);
    assert!(!o.status.success());
    assert!(
        stderr(&o).contains("back.obj") && stderr(&o).contains("part 1"),
        "{}",
        stderr(&o)
    );
    // --boxes does not need it.
    let o = scores(
        dir.path(),
        &[
            "render",
            "chair.json",
            "-o",
            "c.png",
            "--boxes",
            "--size",
            "64x64",
        ],
    );
    assert!(o.status.success(), "{}", stderr(&o));
}

#[test]
fn export_writes_each_format() {
    let dir = chair_dir();
    for (out, extra) in [
        ("out/chair.obj", vec![]),
        ("out/chair.ply", vec![]),
        ("out/chair_ascii.ply", vec!["--ascii"]),
        ("out/chair.glb", vec![]),
    ] {
        let mut args = vec!["export", "chair.json", "-o", out];
        args.extend(extra);
        let o = scores(dir.path(), &args);
        assert!(o.status.success(), "{out}: {}", stderr(&o));
        assert!(String::from_utf8_lossy(&o.stdout).contains("10 part instances"));
    }
    assert!(dir.path().join("out/chair.mtl").exists());
    let ascii = std::fs::read_to_string(dir.path().join("out/chair_ascii.ply")).unwrap();
    assert!(ascii.starts_with("ply\nformat ascii 1.0\n"));
    let glb = std::fs::read(dir.path().join("out/chair.glb")).unwrap();
    assert_eq!(gltf::Gltf::from_slice(&glb).unwrap().meshes().count(), 10);
    // No .mtl when asked not to.
    let o = scores(
        dir.path(),
        &["export", "chair.json", "-o", "plain/c.obj", "--no-mtl"],
    );
    assert!(o.status.success());
    assert!(!dir.path().join("plain/c.mtl").exists());
    assert!(!std::fs::read_to_string(dir.path().join("plain/c.obj"))
        .unwrap()
        .contains("mtllib"));
}

#[test]
fn export_refuses_inputs_and_unknown_formats() {
    let dir = chair_dir();
    let json = std::fs::read(dir.path().join("chair.json")).unwrap();
    std::fs::write(dir.path().join("chair.obj"), &json).unwrap();
    let o = scores(dir.path(), &["export", "chair.obj", "-o", "chair.obj"]);
    assert!(
        !o.status.success() && stderr(&o).contains("refusing"),
        "{}",
        stderr(&o)
    );
    // The .mtl beside an OBJ output is checked too.
    std::fs::write(dir.path().join("chair.mtl"), &json).unwrap();
    let o = scores(dir.path(), &["export", "chair.mtl", "-o", "chair.obj"]);
    assert!(
        !o.status.success() && stderr(&o).contains("refusing"),
        "{}",
        stderr(&o)
    );
    assert_eq!(std::fs::read(dir.path().join("chair.mtl")).unwrap(), json);
    let o = scores(dir.path(), &["export", "chair.json", "-o", "chair.stl"]);
    assert!(
        !o.status.success() && stderr(&o).contains(".glb"),
        "{}",
        stderr(&o)
    );
}

#[test]
fn train_refuses_options_out_of_range_before_reading_anything() {
    let dir = tempfile::tempdir().unwrap();
    for (flag, value, says) in [
        ("--merge-noise", "inf", "--merge-noise must be a finite number"),
        (
            "--merge-distance",
            "inf",
            "--merge-distance must be a finite number",
        ),
        (
            "--merge-fraction",
            "2",
            "--merge-fraction must be between 0 and 1",
        ),
        (
            "--detach-fraction",
            "-0.1",
            "--detach-fraction must be between 0 and 1",
        ),
        ("--batch", "0", "--batch must be at least 1"),
    ] {
        let o = scores(
            dir.path(),
            &[
                "train",
                "--data",
                "no-such-dataset",
                "--out",
                "m",
                &format!("{flag}={value}"),
            ],
        );
        assert!(!o.status.success(), "{flag} {value}");
        let e = stderr(&o);
        assert!(e.contains(says), "{flag} {value}: {e}");
        assert_ne!(o.status.code(), Some(101), "panicked: {e}");
        assert!(!dir.path().join("m").exists());
    }
}
