//! Diagnostics for composition quality on StructMerge trials: what one raw adjustment pass does
//! to the merge error and the energy, with and without snapping, before any acceptance test.
//! `cargo run --release --example merge_probe -- <dataset> <noise> <distance> [shapes]`

mod common;

use scores::bench::merge::{prepare, score, Flex, Setting};
use scores::bench::structmerge::partitions;
use scores::compose::optimize::{apply_adjustment, CompositionModel};
use scores::compose::resample::{energy, NodeScorer};
use scores::io::dataset::{DatasetIndex, Split};
use scores::model::Model;

fn main() -> anyhow::Result<()> {
    let args = common::args(3, "merge_probe -- <dataset> <noise> <distance> [shapes]")?;
    let data = std::path::PathBuf::from(&args[1]);
    let noise: f64 = args[2].parse()?;
    let distance: f64 = args[3].parse()?;
    let n: usize = args.get(4).map(|s| s.parse()).transpose()?.unwrap_or(20);
    let model = Model::load("models/chair")?;
    let index = DatasetIndex::load(&data)?;
    let mut shapes = index.load_shapes(&data, Some(Split::Test))?;
    shapes.retain(|s| s.parts.len() >= 3);
    shapes.truncate(n);
    let setting = Setting {
        noise,
        distance,
        flex: Flex::Exact,
    };
    let mut sums = [0.0f64; 6];
    println!("shape      in_err  adj1    adj3    E_in    E_adj1  E_adj3");
    for s in &shapes {
        let case = &partitions(&s.id, s.parts.len(), 0)[0];
        let p = prepare(s, case, &setting, 0)?;
        let e = |sh: &scores::structure::Shape| -> anyhow::Result<f64> {
            Ok(energy(
                &model.node_errors(&sh.boxes(), std::slice::from_ref(sh.hierarchy.as_ref().unwrap()))?[0],
            ))
        };
        let mut cur = p.input.clone();
        let in_err = score(&cur, &p.truth).error;
        let e_in = e(&cur)?;
        let mut errs = vec![];
        let mut es = vec![];
        for _ in 0..3 {
            let adj = CompositionModel::adjust(&model, &cur.boxes(), cur.hierarchy.as_ref().unwrap())?;
            apply_adjustment(&mut cur, &adj)?;
            errs.push(score(&cur, &p.truth).error);
            es.push(e(&cur)?);
        }
        println!(
            "{:10} {:.4}  {:.4}  {:.4}  {:.3}  {:.3}  {:.3}",
            s.id, in_err, errs[0], errs[2], e_in, es[0], es[2]
        );
        for (k, v) in [in_err, errs[0], errs[2], e_in, es[0], es[2]].iter().enumerate() {
            sums[k] += v / shapes.len() as f64;
        }
    }
    println!(
        "mean       {:.4}  {:.4}  {:.4}  {:.3}  {:.3}  {:.3}",
        sums[0], sums[1], sums[2], sums[3], sums[4], sums[5]
    );
    Ok(())
}
