//! import -> export -> import: a GRASS chair exported as an OBJ of boxes and imported back as
//! a segmented mesh gives the same boxes (every symmetry instance becomes its own part).

use scores::io::export::{export_shape, ExportOptions};
use scores::io::{self, DatasetIndex, ImportOptions, Split};

#[test]
fn grass_export_obj_import_gives_the_same_boxes() {
    let Some(data) = scores::shared_data_for_test("grass-chairs") else {
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let ds = tmp.path().join("grass");
    io::grass::import(&data, &ds, &ImportOptions::default()).unwrap();
    let idx = DatasetIndex::load(&ds).unwrap();
    let mut checked = 0;
    for entry in idx.entries(Some(Split::Test)).step_by(40).take(8) {
        let shape = io::load_shape(ds.join(&entry.file)).unwrap();
        let objs = tmp.path().join("objs");
        let obj = objs.join(format!("{}.obj", shape.id));
        let opts = ExportOptions {
            mtl: false,
            ..Default::default()
        };
        export_shape(&shape, None, &obj, &opts).unwrap();
        let back_dir = tmp.path().join(format!("back-{}", shape.id));
        io::obj::import(&obj, &back_dir, &ImportOptions::default()).unwrap();
        let back = DatasetIndex::load(&back_dir)
            .unwrap()
            .load_shapes(&back_dir, None)
            .unwrap()
            .remove(0);
        let placed = shape.placed_boxes();
        assert_eq!(back.parts.len(), placed.len(), "{}", shape.id);
        let diag = shape.diagonal();
        for (p, b) in back.parts.iter().zip(&placed) {
            // Fitting a box to its own 8 corners recovers it (up to how its axes are written).
            let d = p.obb.corner_distance(&b.obb);
            assert!(d < 1e-6 * diag, "{}: part off by {d}", shape.id);
        }
        checked += 1;
    }
    assert_eq!(checked, 8);
}
