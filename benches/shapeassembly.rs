//! ShapeAssembly: parse + execute, and the whole conversion to a shape, over every program of a
//! category of the shared data (single thread; the importer runs files in parallel).
use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use scores::io::shapeassembly::{convert_text, execute, parse_program};
use scores::structure::builder::BuildOptions;
use std::hint::black_box;
use std::path::{Path, PathBuf};

fn programs(category: &str) -> Option<Vec<(PathBuf, String)>> {
    let dir = scores::shared_data_dir().join("shapeassembly").join(category);
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir).ok()?.map(|e| e.unwrap().path()).collect();
    files.sort();
    Some(
        files
            .into_iter()
            .map(|f| {
                let text = std::fs::read_to_string(&f).unwrap();
                (f, text)
            })
            .collect(),
    )
}

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("shapeassembly");
    g.sample_size(10);
    for category in ["chair", "storage"] {
        let Some(progs) = programs(category) else {
            eprintln!("shared ShapeAssembly data missing: skipping");
            return;
        };
        g.throughput(Throughput::Elements(progs.len() as u64));
        g.bench_function(format!("parse+execute/{category}"), |b| {
            b.iter(|| {
                let mut parts = 0;
                for (path, text) in &progs {
                    let p = parse_program(text, path).unwrap();
                    parts += execute(&p).map(|e| e.parts.len()).unwrap_or(0);
                }
                black_box(parts)
            })
        });
        let opts = BuildOptions::default();
        g.bench_function(format!("convert/{category}"), |b| {
            b.iter(|| {
                let mut parts = 0;
                for (path, text) in &progs {
                    if let Ok(c) = convert_text(text, Path::new(path), "b", Some(category), &opts) {
                        parts += c.shape.parts.len();
                    }
                }
                black_box(parts)
            })
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
