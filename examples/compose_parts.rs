//! Composes the upper parts of one chair with the legs of another through the library API,
//! holding the model in memory: `cargo run --release --example compose_parts [-- A.json B.json]`.
//!
//! Without arguments it uses two synthetic chairs (one with arms); with two shape files it
//! takes the parts of A above A's seat and the parts of B below it. Either way it checks that
//! the result is in one piece and stands, and says what composition changed.

use scores::compose::{compose_sources, ComposeOptions, Source};
use scores::geom::support::support;
use scores::io::load_shape;
use scores::model::Model;
use scores::structure::{synthetic, Shape};

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let (a, b) = match args.as_slice() {
        [] => (
            synthetic::chair(true).to_shape("a"),
            synthetic::chair(false).to_shape("b"),
        ),
        [a, b] => (load_shape(a)?, load_shape(b)?),
        _ => anyhow::bail!("usage: compose_parts [A.json B.json] (two shape files, or none)"),
    };
    // Load once; compose as often as needed.
    let model = Model::open("chair")?; // the shipped model (inside the library); a folder works too
    let (upper, _) = split_at_seat(&a);
    let (_, lower) = split_at_seat(&b);
    let sources = [
        Source {
            parts: Some(upper),
            ..Source::whole(&a)
        },
        Source {
            parts: Some(lower),
            ..Source::whole(&b)
        },
    ];
    let (assembly, composed) = compose_sources(&model, &sources, &ComposeOptions::default())?;
    let floating = scores::compose::optimize::floating_boxes(&composed.shape);
    let boxes: Vec<_> = composed.shape.placed_boxes().iter().map(|p| p.obb).collect();
    let stands = support(&boxes).stands;
    println!(
        "{} + {} parts -> {} parts, energy {:.3} -> {:.3} in {} iterations",
        sources[0].parts.as_ref().map_or(0, Vec::len),
        sources[1].parts.as_ref().map_or(0, Vec::len),
        composed.shape.parts.len(),
        composed.initial_energy,
        composed.log.last().map_or(composed.initial_energy, |l| l.energy),
        composed.log.len(),
    );
    println!(
        "input: {} floating boxes; output: {floating} floating, stands: {stands}",
        scores::compose::optimize::floating_boxes(&assembly.shape)
    );
    for change in &composed.changes {
        println!("  {change}");
    }
    anyhow::ensure!(floating == 0, "the composed shape has {floating} floating boxes");
    anyhow::ensure!(stands, "the composed shape does not stand");
    Ok(())
}

/// The shape's parts whose centres lie at or above, and below, the centre of its largest
/// horizontal slab (the seat, for a chair).
fn split_at_seat(shape: &Shape) -> (Vec<usize>, Vec<usize>) {
    let extent = |i: usize, dir: scores::geom::Vec3| {
        let b = &shape.parts[i].obb;
        (0..3)
            .map(|k| b.axes[k].dot(&dir).abs() * b.lengths[k])
            .sum::<f64>()
    };
    let (x, y, z) = (
        scores::geom::Vec3::x(),
        scores::geom::Vec3::y(),
        scores::geom::Vec3::z(),
    );
    let slab = |i: usize| {
        let (ex, ey, ez) = (extent(i, x), extent(i, y), extent(i, z));
        if ey < ex.min(ez) {
            ex * ez
        } else {
            0.0
        }
    };
    let seat = (0..shape.parts.len())
        .max_by(|&i, &j| slab(i).total_cmp(&slab(j)))
        .unwrap_or(0);
    let cut = shape.parts[seat].obb.center.y;
    (0..shape.parts.len()).partition(|&i| shape.parts[i].obb.center.y >= cut)
}
