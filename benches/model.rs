//! Throughput of the batched SCORES networks (nodes/second): forward passes, training steps,
//! VQ errors of many candidate hierarchies, and the plan construction alone.
use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use scores::model::{Model, ModelConfig, Snap};
use scores::train::adam::Adam;
use scores::train::data::refs;
use scores::train::synthetic::random_forest;
use scores::train::{fit_normalizer, losses, TrainConfig};

fn bench(c: &mut Criterion) {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    // GRASS chairs have about 8 leaves and 17 nodes per shape.
    let trees = random_forest(64, 14, &mut rng);
    let cfg = ModelConfig {
        normalizer: fit_normalizer(&trees),
        ..ModelConfig::default()
    };
    let model = Model::new(cfg, 1).unwrap();
    let forest = refs(&trees);
    let plan = model.plan(&forest).unwrap();
    let nodes = plan.num_nodes() as u64;

    let mut g = c.benchmark_group("model");
    g.throughput(Throughput::Elements(nodes));
    g.bench_function("plan_64_trees", |b| b.iter(|| model.plan(&forest).unwrap()));
    g.bench_function("forward_64_trees", |b| {
        b.iter(|| {
            let plan = model.plan(&forest).unwrap();
            model.forward(&plan, Snap::Hard, true, true).unwrap()
        })
    });
    g.bench_function("vq_errors_64_trees", |b| {
        b.iter(|| model.vq_errors_forest(&forest).unwrap())
    });
    let tc = TrainConfig::default();
    let commit = vec![true; forest.len()];
    let train_model = model.clone();
    let mut adam = Adam::new(train_model.params().vars_with(&["enc.", "dec."]), 1e-5).unwrap();
    g.bench_function("train_step_64_trees", |b| {
        b.iter(|| {
            let bl = losses::reconstruction(&train_model, &forest, &forest, &commit, false, &tc).unwrap();
            let grads = bl.loss.backward().unwrap();
            adam.step(&grads).unwrap()
        })
    });
    g.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(10);
    targets = bench
}
criterion_main!(benches);
