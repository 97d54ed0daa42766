//! Part retrieval queries and least-squares docking (src/transfer).
//!
//! `cargo bench --bench transfer`
use criterion::{criterion_group, criterion_main, Criterion};
use scores::geom::Obb;
use scores::io::export::box_mesh;
use scores::io::obj::write_obj;
use scores::structure::synthetic::random_chair;
use scores::structure::{Part, Shape};
use scores::transfer::retrieval::{describe_shape, DatabaseOptions, DescriptorWeights};
use scores::transfer::{dock, DockingOptions, PartDatabase, SourceGeometry};
use std::hint::black_box;

fn bench_query(c: &mut Criterion) {
    // 60 chairs, ~500 parts (the size of the PSB part database), geometry only.
    let dir = tempfile::tempdir().unwrap();
    let shapes: Vec<Shape> = (0..60)
        .map(|seed| {
            let s = random_chair(seed);
            let parts = s
                .boxes
                .iter()
                .enumerate()
                .map(|(k, b)| {
                    let name = format!("{seed}/part_{k}.obj");
                    write_obj(dir.path().join(&name), &box_mesh(b)).unwrap();
                    let mut p = Part::from_obb(*b);
                    p.mesh = Some(name);
                    p
                })
                .collect();
            Shape::new(format!("{seed}"), parts, None)
        })
        .collect();
    let geometry: Vec<SourceGeometry> = shapes
        .iter()
        .map(|shape| SourceGeometry {
            shape,
            folder: Some(dir.path()),
            rotation: nalgebra::Matrix3::identity(),
        })
        .collect();
    let opts = DatabaseOptions::default();
    c.bench_function("retrieval/build_60_shapes", |b| {
        b.iter(|| PartDatabase::from_shapes(black_box(&geometry), "bench", None, &opts).unwrap())
    });
    let db = PartDatabase::from_shapes(&geometry, "bench", None, &opts).unwrap();
    let query = random_chair(1000);
    let query = Shape::new(
        "q",
        query.boxes.iter().map(|b| Part::from_obb(*b)).collect(),
        None,
    );
    let q = describe_shape(&query, None)[3].clone();
    let w = DescriptorWeights::default();
    c.bench_function(&format!("retrieval/query_5_of_{}", db.len()), |b| {
        b.iter(|| db.query(black_box(&q), None, 5, &w))
    });
}

fn bench_dock(c: &mut Criterion) {
    let s = random_chair(7);
    // Parts 90% of their boxes: every contact has a small gap.
    let shape = Shape::new("s", s.boxes.iter().map(|b| Part::from_obb(*b)).collect(), None);
    let meshes: Vec<Option<_>> = s
        .boxes
        .iter()
        .map(|b| {
            Some(box_mesh(&Obb {
                lengths: b.lengths * 0.9,
                ..*b
            }))
        })
        .collect();
    let opts = DockingOptions::default();
    c.bench_function(&format!("docking/chair_{}_parts", s.boxes.len()), |b| {
        b.iter(|| {
            let mut sh = shape.clone();
            let mut m = meshes.clone();
            dock(&mut sh, &mut m, &opts, &|_, _| true)
        })
    });
}

criterion_group!(benches, bench_query, bench_dock);
criterion_main!(benches);
