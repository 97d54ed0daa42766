//! Cross-category composition on real ShapeAssembly shapes (the paper's chair + table merge):
//! a table top on chair legs with the PartNet table model, and a chair's seat and back on
//! table legs with the PartNet chair model. Needs the shared data (see `scores::shared_data_for_test`).

use scores::compose::optimize::ComposeOptions;
use scores::geom::contact::{box_distance, ContactGraph};
use scores::geom::{Obb, Vec3};
use scores::io::shapeassembly::convert_file;
use scores::jobs::compose::SourceSpec;
use scores::jobs::compose::{run, ComposeJob, ComposeReport};
use scores::structure::Shape;
use std::path::{Path, PathBuf};

/// Validation-split shapes (not seen in training): a square 4-legged table (top = part 0,
/// legs 1-4), a 4-legged chair (seat 0, back 1, legs 2-5) and a wide-seated chair (seat 0,
/// back 1).
const TABLE: &str = "table/22133.txt";
const CHAIR: &str = "chair/1359.txt";
const WIDE_CHAIR: &str = "chair/2270.txt";

fn model(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("models").join(name)
}

/// The two sources converted from their programs and saved as shape files in `dir`.
fn sources(dir: &Path) -> Option<(PathBuf, PathBuf, PathBuf)> {
    let data = scores::shared_data_for_test("shapeassembly")?;
    let save = |rel: &str, id: &str, cat: &str| {
        let shape = convert_file(data.join(rel), id, Some(cat)).unwrap().shape;
        let path = dir.join(format!("{id}.json"));
        scores::io::save_shape(&shape, &path).unwrap();
        path
    };
    Some((
        save(TABLE, "table-22133", "table"),
        save(CHAIR, "chair-1359", "chair"),
        save(WIDE_CHAIR, "chair-2270", "chair"),
    ))
}

fn compose(
    model_dir: PathBuf,
    sources: Vec<SourceSpec>,
    offset: Vec3,
    out: PathBuf,
) -> (Shape, ComposeReport) {
    let job = ComposeJob {
        model_dir,
        sources,
        offsets: vec![(1, offset)],
        // Exact composition (eta 1: no re-synthesis), as in the README example.
        options: ComposeOptions {
            iterations: 8,
            eta_threshold: 1.0,
            ..Default::default()
        },
        out_dir: out.clone(),
        overwrite: false,
        any_category: false,
        scale_to: None,
        parts_db: None,
        docking: true,
        rotations: vec![],
        auto_orient: false,
        pictures: true,
        extra_files: vec![],
    };
    let (composition, report) = run(&job).unwrap();
    let written = scores::io::load_shape(out.join("composed.json")).unwrap();
    assert_eq!(written.parts.len(), composition.shape.parts.len());
    assert!(out.join("before_after.png").is_file());
    (composition.shape, report)
}

fn spec(path: &Path, parts: &[usize]) -> SourceSpec {
    SourceSpec {
        path: path.to_path_buf(),
        parts: Some(parts.to_vec()),
    }
}

/// Parts whose provenance is `source`.
fn from_source(shape: &Shape, source: &str) -> Vec<usize> {
    (0..shape.parts.len())
        .filter(|&i| {
            shape.parts[i]
                .provenance
                .as_ref()
                .is_some_and(|p| p.shape == source)
        })
        .collect()
}

fn top_y(b: &Obb) -> f64 {
    b.corners().iter().map(|c| c.y).fold(f64::NEG_INFINITY, f64::max)
}

fn bottom_y(b: &Obb) -> f64 {
    b.corners().iter().map(|c| c.y).fold(f64::INFINITY, f64::min)
}

/// What both compositions must give: parts from both sources, an energy no higher than the
/// input's, one connected piece (contact within 2% of the diagonal), every support touching
/// the slab it carries and standing under it.
fn check(shape: &Shape, report: &ComposeReport, slab_source: &str, slab_parts: usize, legs_source: &str) {
    assert!(
        report.final_energy <= report.initial_energy,
        "energy rose: {} -> {}",
        report.initial_energy,
        report.final_energy
    );
    let slab = from_source(shape, slab_source);
    let legs = from_source(shape, legs_source);
    assert_eq!(slab.len(), slab_parts, "{slab_source} parts kept");
    assert!(legs.len() >= 2, "{legs_source}: {} parts kept", legs.len());
    let boxes = shape.boxes();
    let graph = ContactGraph::build(&boxes, 0.02);
    assert!(graph.is_connected(), "not one piece: {:?}", graph.components());
    let diag = scores::geom::contact::shape_diagonal(&boxes);
    let lowest_slab = slab
        .iter()
        .map(|&i| bottom_y(&boxes[i]))
        .fold(f64::INFINITY, f64::min);
    for &l in &legs {
        let gap = slab
            .iter()
            .map(|&s| box_distance(&boxes[l], &boxes[s]))
            .fold(f64::INFINITY, f64::min);
        assert!(gap <= 0.02 * diag, "leg {l} is {gap} from the slab");
        assert!(
            top_y(&boxes[l]) < lowest_slab + 0.1 * diag,
            "leg {l} does not stand under the slab"
        );
        assert!(
            bottom_y(&boxes[l]) < lowest_slab - 0.2 * diag,
            "leg {l} is too short"
        );
    }
}

#[test]
fn table_top_on_chair_legs_with_the_table_model() {
    let tmp = tempfile::tempdir().unwrap();
    let Some((table, chair, _)) = sources(tmp.path()) else {
        return;
    };
    // The offset lifts the chair legs (centred with their chair) up to the table top.
    let (shape, report) = compose(
        model("partnet-table"),
        vec![spec(&table, &[0]), spec(&chair, &[2, 3, 4, 5])],
        Vec3::new(0.0, 0.39, 0.0),
        tmp.path().join("out"),
    );
    assert_eq!((report.input_parts, report.output_parts), (5, 5));
    check(&shape, &report, "table-22133", 1, "chair-1359");
}

#[test]
fn chair_seat_and_back_on_table_legs_with_the_chair_model() {
    let tmp = tempfile::tempdir().unwrap();
    let Some((table, _, chair)) = sources(tmp.path()) else {
        return;
    };
    // The offset lowers the table legs (centred with their table) to the seat's underside.
    let (shape, report) = compose(
        model("partnet-chair"),
        vec![spec(&chair, &[0, 1]), spec(&table, &[1, 2, 3, 4])],
        Vec3::new(0.0, -0.62, 0.0),
        tmp.path().join("out"),
    );
    assert_eq!((report.input_parts, report.output_parts), (6, 6));
    check(&shape, &report, "chair-2270", 2, "table-22133");
}

#[test]
fn foreign_sources_need_any_category() {
    let tmp = tempfile::tempdir().unwrap();
    let Some((table, _, _)) = sources(tmp.path()) else {
        return;
    };
    let job = ComposeJob {
        model_dir: model("partnet-chair"),
        sources: vec![spec(&table, &[0]), spec(&table, &[1, 2, 3, 4])],
        offsets: Vec::new(),
        options: ComposeOptions::default(),
        out_dir: tmp.path().join("out"),
        overwrite: false,
        any_category: false,
        scale_to: None,
        parts_db: None,
        docking: true,
        rotations: vec![],
        auto_orient: false,
        pictures: true,
        extra_files: vec![],
    };
    let err = run(&job).unwrap_err().to_string();
    assert!(
        err.contains("trained on chair shapes") && err.contains("any_category"),
        "{err}"
    );
    assert!(!tmp.path().join("out").join("composed.json").exists());
}
