//! Contact measures of each test shape as it is (`o`) and with its lower parts lowered by 5%
//! and 10% of the diagonal (`l5`, `l10`), as CSV: flush faces (per touching pair, how far the
//! nearest of their up-axis extents are from coinciding, capped at 0.01-0.05 of the diagonal,
//! summed), touching pairs (`contacts`, within 1% of the diagonal; what the energy's contact
//! term counts), those whose penetration depth is within 1% (`shallow`), and each box's touching
//! pairs capped at 1, 2 or 3, summed (`sat1`-`sat3`). Behind the contact term's choice in
//! docs/results.md: `cargo run --release --example flush_probe -- <dataset> [category]`.
use scores::bench::cross::{split_parts, CutRule};
use scores::bench::energy::lowered;
use scores::geom::contact::{boxes_touch, penetration_depth, shape_diagonal};
use scores::geom::Obb;
use scores::io::dataset::{DatasetIndex, Split};

fn flush(boxes: &[Obb], caps: &[f64]) -> Vec<f64> {
    let diag = shape_diagonal(boxes).max(1e-12);
    let ext: Vec<(f64, f64)> = boxes
        .iter()
        .map(|b| {
            let (lo, hi) = b.aabb();
            (lo.y, hi.y)
        })
        .collect();
    let mut out = vec![0.0; caps.len() + 5];
    let mut degree = vec![0usize; boxes.len()];
    for i in 0..boxes.len() {
        for j in i + 1..boxes.len() {
            if !boxes_touch(&boxes[i], &boxes[j], 0.01 * diag) {
                continue;
            }
            out[caps.len()] += 1.0;
            degree[i] += 1;
            degree[j] += 1;
            if penetration_depth(&boxes[i], &boxes[j]) <= 0.01 * diag {
                out[caps.len() + 1] += 1.0;
            }
            let (a, b) = (ext[i], ext[j]);
            let d = [a.0 - b.0, a.0 - b.1, a.1 - b.0, a.1 - b.1]
                .iter()
                .map(|x| x.abs())
                .fold(f64::INFINITY, f64::min)
                / diag;
            for (o, c) in out.iter_mut().zip(caps) {
                *o += d.min(*c);
            }
        }
    }
    for k in 1..=3 {
        out[caps.len() + 1 + k] = degree.iter().map(|&d| d.min(k) as f64).sum();
    }
    out
}

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let data = std::path::Path::new(&args[1]);
    let mut index = DatasetIndex::load(data)?;
    if let Some(cat) = args.get(2) {
        index = scores::train::data::select_category(&index, cat)?;
    }
    let shapes = index.load_shapes(data, Some(Split::Test))?;
    let caps = [0.01, 0.02, 0.03, 0.05];
    print!("shape");
    for k in ["o", "l5", "l10"] {
        for c in caps {
            print!(",{k}_{c}");
        }
        print!(",{k}_contacts,{k}_shallow,{k}_sat1,{k}_sat2,{k}_sat3");
    }
    println!();
    for s in &shapes {
        let (_u, lower) = split_parts(s, CutRule::Seat);
        print!("{}", s.id);
        for drop in [0.0, 0.05, 0.10] {
            let l = lowered(s, &lower, drop * s.diagonal());
            let boxes: Vec<Obb> = l.placed_boxes().iter().map(|b| b.obb).collect();
            for f in flush(&boxes, &caps) {
                print!(",{f:.5}");
            }
        }
        println!();
    }
    Ok(())
}
