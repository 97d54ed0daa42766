//! PSB import path: OFF parsing, box fitting of a real part, the whole 60-model import.
use criterion::{criterion_group, criterion_main, Criterion};
use scores::geom::fit::fit_mesh;
use scores::geom::Mesh;
use scores::io::off::read_off;
use scores::io::seg::read_seg;
use scores::io::{psb, ImportOptions};

fn bench(c: &mut Criterion) {
    let data = scores::shared_data_dir().join("psb");
    if !data.join("off").exists() {
        eprintln!("skipping: {} not found", data.display());
        return;
    }
    let off = data.join("off/101.off");
    c.bench_function("read_off chair 101 (17k faces)", |b| {
        b.iter(|| read_off(&off).unwrap())
    });

    let m = read_off(&off).unwrap();
    let seg = read_seg(data.join("seg/101/101_0.seg"), m.faces).unwrap();
    let part = |s: u32| {
        Mesh {
            positions: m.mesh.positions.clone(),
            triangles: (0..m.faces)
                .filter(|&t| seg[t] == s)
                .map(|t| m.mesh.triangles[t])
                .collect(),
        }
        .compacted()
    };
    let (seat, leg) = (part(0), part(6));
    c.bench_function("fit_mesh chair 101 seat+back (7.8k faces)", |b| {
        b.iter(|| fit_mesh(&seat).unwrap())
    });
    c.bench_function("fit_mesh chair 101 leg (600 faces)", |b| {
        b.iter(|| fit_mesh(&leg).unwrap())
    });

    let mut g = c.benchmark_group("psb import");
    g.sample_size(10);
    g.bench_function("60 models", |b| {
        b.iter(|| {
            let tmp = tempfile::tempdir().unwrap();
            psb::import(&data, &tmp.path().join("ds"), &ImportOptions::default()).unwrap()
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
