//! How large composed shapes come out: for StructMerge trials, the scale of the similarity fit of
//! output part centres (by provenance) to their truth, and the ratio of bounding diagonals.
//! `cargo run --release --example scale_probe -- <dataset> <model> [noise] [distance] [flex]`
mod common;
use scores::bench::merge::{score, Flex, Pick, Prepared, Setting};
use scores::compose::optimize::{compose, ComposeOptions};
use scores::model::Model;
use scores::structure::Shape;
type V = nalgebra::Vector3<f64>;
fn fit(out: &Shape, p: &Prepared) -> (f64, f64) {
    let truth = &p.truth;
    let pairs: Vec<(V, V)> = out
        .parts
        .iter()
        .filter_map(|q| {
            q.provenance
                .as_ref()
                .and_then(|v| p.truth_part(v))
                .map(|t| (truth.parts[t].obb.center, q.obb.center))
        })
        .collect();
    let n = pairs.len() as f64;
    let tb = pairs.iter().map(|x| x.0).sum::<V>() / n;
    let ob = pairs.iter().map(|x| x.1).sum::<V>() / n;
    let s = pairs.iter().map(|(t, o)| (o - ob).dot(&(t - tb))).sum::<f64>()
        / pairs.iter().map(|(t, _)| (t - tb).norm_squared()).sum::<f64>();
    let spread = (pairs.iter().map(|(_, o)| (o - ob).norm_squared()).sum::<f64>()
        / pairs.iter().map(|(t, _)| (t - tb).norm_squared()).sum::<f64>())
    .sqrt();
    (s, spread)
}
fn main() -> anyhow::Result<()> {
    let args = common::args(2, "scale_probe -- <dataset> <model> [noise] [distance] [flex]")?;
    let data = std::path::PathBuf::from(&args[1]);
    let model = Model::load(&args[2])?;
    let noise: f64 = args.get(3).map(|s| s.parse()).transpose()?.unwrap_or(0.05);
    let distance: f64 = args.get(4).map(|s| s.parse()).transpose()?.unwrap_or(0.2);
    let flex = match args.get(5).map(|s| s.as_str()) {
        Some("missing") => Flex::Missing(Pick::Lowest),
        _ => Flex::Exact,
    };
    let opts = ComposeOptions {
        eta_threshold: 1.0,
        ..Default::default()
    };
    let (mut si, mut so, mut spi, mut spo, mut di, mut dout, mut ei, mut eo) =
        (vec![], vec![], vec![], vec![], vec![], vec![], 0.0, 0.0);
    let mut lens: Vec<f64> = Vec::new();
    let setting = Setting {
        noise,
        distance,
        flex,
    };
    for (_, p) in common::trials(&data, 100, 2, setting)? {
        let c = compose(&model, &p.input, &opts)?;
        let (a, b) = fit(&p.input, &p);
        si.push(a);
        spi.push(b);
        let (a, b) = fit(&c.shape, &p);
        so.push(a);
        spo.push(b);
        for q in &c.shape.parts {
            if let Some(t) = q.provenance.as_ref().and_then(|v| p.truth_part(v)) {
                lens.push(q.obb.lengths.sum() / p.truth.parts[t].obb.lengths.sum());
            }
        }
        di.push(p.input.diagonal() / p.truth.diagonal());
        dout.push(c.shape.diagonal() / p.truth.diagonal());
        ei += score(&p.input, &p.truth).error;
        eo += score(&c.shape, &p.truth).error;
    }
    let n = si.len() as f64;

    lens.sort_by(f64::total_cmp);
    println!(
        "output part size / truth part size: {:.3} {:.3} {:.3}",
        lens[lens.len() / 4],
        lens[lens.len() / 2],
        lens[3 * lens.len() / 4]
    );
    let q = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        format!(
            "{:.3} {:.3} {:.3}",
            v[v.len() / 4],
            v[v.len() / 2],
            v[3 * v.len() / 4]
        )
    };
    println!(
        "{} trials, merge error input {:.4} output {:.4}",
        si.len(),
        ei / n,
        eo / n
    );
    println!("fit scale: input {} | output {}", q(&mut si), q(&mut so));
    println!("spread ratio: input {} | output {}", q(&mut spi), q(&mut spo));
    println!("diagonal ratio: input {} | output {}", q(&mut di), q(&mut dout));
    Ok(())
}
