//! I/O benchmarks. GRASS: reading the three MAT-files, decoding every shape, and writing the
//! dataset folder, separately and as the whole import (`scores import grass`).
use criterion::{criterion_group, criterion_main, Criterion};
use scores::io::dataset::DatasetWriter;
use scores::io::grass::{self, GrassData};
use scores::io::mat::MatFile;
use scores::io::ImportOptions;
use std::hint::black_box;
use std::path::Path;

fn bench_grass(c: &mut Criterion) {
    let dir = scores::shared_data_dir().join("grass-chairs");
    if !dir.join(grass::BOX_FILE).exists() {
        eprintln!("grass benches skipped: {} not found", dir.display());
        return;
    }
    let mut g = c.benchmark_group("grass");
    g.sample_size(10);

    let box_bytes = std::fs::read(dir.join(grass::BOX_FILE)).unwrap();
    g.bench_function("parse_box_mat_in_memory", |b| {
        b.iter(|| MatFile::parse(black_box(&box_bytes), Path::new("box_data.mat")).unwrap())
    });
    g.bench_function("read_three_mat_files", |b| {
        b.iter(|| GrassData::read(&dir).unwrap())
    });
    let data = GrassData::read(&dir).unwrap();
    let opts = ImportOptions::default();
    g.bench_function("decode_all_shapes", |b| {
        b.iter(|| grass::decode_all(black_box(&data), &opts).unwrap())
    });

    let decoded = grass::decode_all(&data, &opts).unwrap();
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("ds");
    g.bench_function("write_dataset", |b| {
        b.iter(|| {
            let mut w = DatasetWriter::create(&out, "grass", "bench", "bench", true).unwrap();
            for (d, split) in &decoded.kept {
                w.add(&d.shape, *split).unwrap();
            }
            w.finish().unwrap()
        })
    });
    let overwrite = ImportOptions {
        overwrite: true,
        ..ImportOptions::default()
    };
    g.bench_function("import_all", |b| {
        b.iter(|| grass::import(&dir, &out, &overwrite).unwrap())
    });
    g.finish();
}

criterion_group!(benches, bench_grass);
criterion_main!(benches);
