//! Costs that grow with the input (the targets of the robustness issue): the hierarchy
//! builder and an OBJ import at 2,000 parts, the contact guard at 1,000 boxes, a whole
//! composition of 1,000 parts, and a whole `scores compose` job of two chairs with and without
//! pictures.
//!
//! `cargo bench --bench scale`
use criterion::{criterion_group, BenchmarkId, Criterion};
use scores::compose::optimize::{compose, ComposeOptions};
use scores::geom::contact::{contact_components, shape_diagonal};
use scores::geom::{Obb, Vec3};
use scores::io::obj::parse_obj;
use scores::io::save_shape;
use scores::jobs::compose::SourceSpec;
use scores::jobs::compose::{run, ComposeJob};
use scores::model::Model;
use scores::render::sample_chair;
use scores::structure::builder::{build_hierarchy, BuildOptions};
use scores::structure::{Part, Shape};
use std::hint::black_box;
use std::path::Path;

/// `n` boxes on a square grid, touching their neighbours, of a few sizes.
fn grid(n: usize) -> Vec<Obb> {
    let side = (n as f64).sqrt().ceil() as usize;
    (0..n)
        .map(|k| {
            let (x, z) = ((k % side) as f64, (k / side) as f64);
            let s = 0.6 + 0.1 * ((k * 7) % 4) as f64;
            Obb::axis_aligned(Vec3::new(x, s / 2.0, z), Vec3::new(s, s, s))
        })
        .collect()
}

/// A segmented OBJ text: one group per box of [`grid`].
fn grid_obj(n: usize) -> String {
    let mut text = String::new();
    for (k, b) in grid(n).iter().enumerate() {
        text.push_str(&format!("g part{k}\n"));
        for c in b.corners() {
            text.push_str(&format!("v {} {} {}\n", c.x, c.y, c.z));
        }
        let v = 8 * k;
        // Corner order of `Obb::corners`: bit 0 x, bit 1 y, bit 2 z.
        for f in [
            [1, 3, 4, 2],
            [5, 6, 8, 7],
            [1, 2, 6, 5],
            [3, 7, 8, 4],
            [1, 5, 7, 3],
            [2, 4, 8, 6],
        ] {
            text.push_str(&format!(
                "f {} {} {} {}\n",
                v + f[0],
                v + f[1],
                v + f[2],
                v + f[3]
            ));
        }
    }
    text
}

fn bench_scale(c: &mut Criterion) {
    let opts = BuildOptions::default();
    let mut g = c.benchmark_group("scale");
    g.sample_size(10);
    for n in [1000, 2000] {
        let boxes = grid(n);
        g.bench_with_input(BenchmarkId::new("build_hierarchy", n), &boxes, |b, boxes| {
            b.iter(|| build_hierarchy(black_box(boxes), &opts))
        });
    }
    let text = grid_obj(2000);
    g.bench_function("obj_parse_fit_build/2000", |b| {
        b.iter(|| {
            let groups = parse_obj(black_box(&text), Path::new("grid.obj")).unwrap();
            let boxes: Vec<Obb> = groups
                .iter()
                .map(|g| scores::geom::fit::fit_mesh(&g.mesh).unwrap())
                .collect();
            build_hierarchy(&boxes, &opts)
        })
    });
    let boxes = grid(1000);
    let tol = 0.02 * shape_diagonal(&boxes);
    g.bench_function("contact_components/1000", |b| {
        b.iter(|| contact_components(black_box(&boxes), tol))
    });
    let model = Model::load(concat!(env!("CARGO_MANIFEST_DIR"), "/models/chair")).unwrap();
    let h = build_hierarchy(&boxes, &opts);
    let shape = Shape::new(
        "grid",
        boxes.iter().map(|b| Part::from_obb(*b)).collect(),
        Some(h),
    );
    let copts = ComposeOptions {
        single_source: true,
        ..ComposeOptions::default()
    };
    g.bench_function("compose/1000_parts", |b| {
        b.iter(|| compose(&model, black_box(&shape), &copts).unwrap())
    });
    g.finish();

    // The whole job of `scores compose` on two chairs (model load, composition, meshes,
    // export, pictures), as a user runs it.
    let tmp = tempfile::tempdir().unwrap();
    let chair = tmp.path().join("chair.json");
    save_shape(&sample_chair(), &chair).unwrap();
    let mut g = c.benchmark_group("compose_job");
    g.sample_size(20);
    for pictures in [false, true] {
        let name = if pictures {
            "two_chairs/pictures"
        } else {
            "two_chairs/no_pictures"
        };
        let mut k = 0;
        g.bench_function(name, |b| {
            b.iter(|| {
                k += 1;
                let job = ComposeJob {
                    model_dir: concat!(env!("CARGO_MANIFEST_DIR"), "/models/chair").into(),
                    sources: vec![
                        SourceSpec {
                            path: chair.clone(),
                            parts: Some(vec![0, 1]),
                        },
                        SourceSpec {
                            path: chair.clone(),
                            parts: Some(vec![2, 3, 4]),
                        },
                    ],
                    offsets: vec![],
                    options: ComposeOptions::default(),
                    out_dir: tmp.path().join(format!("out{k}-{pictures}")),
                    overwrite: false,
                    any_category: true,
                    scale_to: None,
                    parts_db: None,
                    docking: true,
                    rotations: vec![],
                    auto_orient: false,
                    pictures,
                    extra_files: vec![],
                };
                run(&job).unwrap()
            })
        });
    }
    g.finish();
}

criterion_group!(benches, bench_scale);

fn main() {
    std::env::set_var("RAYON_NUM_THREADS", "1");
    benches();
    Criterion::default().configure_from_args().final_summary();
}
