//! Hierarchy building from bare boxes and the box contact queries it rests on.
//!
//! `cargo bench --bench builder`
use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use scores::geom::contact::{box_distance, closest_points, overlap_volume};
use scores::structure::builder::{build_hierarchy, detect_symmetry_groups, BuildOptions};
use scores::structure::synthetic::{chair, random_structured};
use std::hint::black_box;

fn bench_build(c: &mut Criterion) {
    let opts = BuildOptions::default();
    let mut g = c.benchmark_group("build_hierarchy");
    for n in [10, 30, 60] {
        let s = random_structured(n, 42);
        g.bench_with_input(BenchmarkId::new("structured", n), &s.boxes, |b, boxes| {
            b.iter(|| build_hierarchy(black_box(boxes), &opts))
        });
    }
    let s = chair(true);
    g.bench_function("chair8", |b| {
        b.iter(|| build_hierarchy(black_box(&s.boxes), &opts))
    });
    g.finish();

    let s = random_structured(30, 42);
    c.bench_function("detect_symmetry_groups/structured/30", |b| {
        b.iter(|| detect_symmetry_groups(black_box(&s.boxes), &opts))
    });
}

fn bench_contact(c: &mut Criterion) {
    let s = random_structured(30, 7);
    let pairs: Vec<_> = (0..s.boxes.len())
        .flat_map(|i| (i + 1..s.boxes.len()).map(move |j| (i, j)))
        .collect();
    let mut g = c.benchmark_group("contact_435_pairs");
    g.bench_function("box_distance", |b| {
        b.iter(|| {
            pairs
                .iter()
                .map(|&(i, j)| box_distance(&s.boxes[i], &s.boxes[j]))
                .sum::<f64>()
        })
    });
    g.bench_function("closest_points", |b| {
        b.iter(|| {
            pairs
                .iter()
                .map(|&(i, j)| closest_points(&s.boxes[i], &s.boxes[j]).distance)
                .sum::<f64>()
        })
    });
    g.bench_function("overlap_volume", |b| {
        b.iter(|| {
            pairs
                .iter()
                .map(|&(i, j)| overlap_volume(&s.boxes[i], &s.boxes[j]))
                .sum::<f64>()
        })
    });
    g.finish();
}

criterion_group!(benches, bench_build, bench_contact);
criterion_main!(benches);
