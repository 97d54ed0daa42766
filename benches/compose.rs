//! Composition speed on one core: a 30-part composition (20 iterations, M = N = 10) and
//! merges of 5 to 8 parts of GRASS test chairs (16 iterations), as `scores bench speed` runs
//! them. Uses the shared GRASS data when present, synthetic shapes otherwise.
use criterion::{criterion_group, Criterion};

use scores::bench::speed::{standard_cases, Timed};
use scores::compose::optimize::compose;
use scores::model::Model;

const MERGES: usize = 4;

fn bench(c: &mut Criterion) {
    let model = Model::load(concat!(env!("CARGO_MANIFEST_DIR"), "/models/chair")).unwrap();
    let data = scores::shared_data_dir().join("grass-chairs");
    let (cases, source) = standard_cases(Some(&data), MERGES, 20, 16).unwrap();
    eprintln!("compose bench: {source}");
    let mut g = c.benchmark_group("compose");
    for (i, case) in cases.iter().enumerate() {
        let name = if i == 0 {
            format!("{}_parts_20_iterations", case.input.parts.len())
        } else {
            format!("merge_{}_parts_16_iterations_{i}", case.input.parts.len())
        };
        g.bench_function(name, |b| {
            b.iter(|| compose(&model, &case.input, &case.options).unwrap())
        });
    }
    // The timing wrapper itself must cost nothing measurable.
    let first = &cases[1];
    g.bench_function("merge_timed_1", |b| {
        b.iter(|| compose(&Timed::new(&model), &first.input, &first.options).unwrap())
    });
    g.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(10);
    targets = bench
}

fn main() {
    // One core: rayon and candle's matrix products (gemm) both read this.
    std::env::set_var("RAYON_NUM_THREADS", "1");
    benches();
    Criterion::default().configure_from_args().final_summary();
}
