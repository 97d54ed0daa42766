//! Rendering and export speed: `cargo bench --bench render`.
use criterion::{criterion_group, criterion_main, Criterion};
use nalgebra::Rotation3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use scores::geom::{Obb, Vec3};
use scores::io::export::{placed_parts, to_glb, to_obj};
use scores::render::{render_shape, sample_chair, RenderOptions, View};
use scores::structure::{Part, Shape};

/// 30 randomly oriented boxes in the unit cube (more overlap than a real chair: a hard case).
fn thirty_boxes() -> Shape {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let parts = (0..30)
        .map(|_| {
            let r =
                Rotation3::from_euler_angles(rng.random::<f64>(), rng.random::<f64>(), rng.random::<f64>());
            let c = Vec3::from_fn(|_, _| rng.random_range(-0.5..0.5));
            let l = Vec3::from_fn(|_, _| rng.random_range(0.05..0.4));
            Part::from_obb(Obb::from_frame(c, l, r * Vec3::x(), r * Vec3::y()))
        })
        .collect();
    Shape::new("random-30", parts, None)
}

fn bench(c: &mut Criterion) {
    let shape = thirty_boxes();
    let chair = sample_chair();
    let mut g = c.benchmark_group("render");
    g.sample_size(20);
    for ss in [2, 3] {
        let opts = RenderOptions {
            supersample: ss,
            ..Default::default()
        };
        g.bench_function(format!("30 boxes 800x600 ss{ss}"), |b| {
            b.iter(|| render_shape(&shape, None, &opts).unwrap())
        });
    }
    let four = RenderOptions {
        views: View::standard(4),
        panel_width: 400,
        panel_height: 400,
        ..Default::default()
    };
    g.bench_function("sample chair 4 views 400x400 ss3", |b| {
        b.iter(|| render_shape(&chair, None, &four).unwrap())
    });
    g.finish();
    let parts = placed_parts(&shape, None, true).unwrap();
    c.bench_function("export 30 boxes glb", |b| {
        b.iter(|| to_glb(&shape, &parts, &[]).unwrap())
    });
    c.bench_function("export 30 boxes obj", |b| b.iter(|| to_obj(&shape, &parts, None)));
}

criterion_group!(benches, bench);
criterion_main!(benches);
