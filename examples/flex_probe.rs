//! Diagnostics for flexible composition: for inputs missing their lowest part, which internal
//! nodes pass the eta threshold, what re-synthesising each gives (box count, mean error), and
//! what re-synthesising the node that holds the gap would give.
//! `cargo run --release --example flex_probe -- <dataset> <model> [shapes] [eta]`

use scores::bench::merge::{prepare, Flex, Pick, Setting};
use scores::bench::structmerge::partitions;
use scores::compose::optimize::{eta, mean_internal_error, splice_substructure, CompositionModel};
use scores::compose::resample::NodeScorer;
use scores::io::dataset::{DatasetIndex, Split};
use scores::model::Model;
use scores::structure::Node;

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let data = std::path::PathBuf::from(&args[1]);
    let model = Model::load(&args[2])?;
    let n: usize = args.get(3).map(|s| s.parse()).transpose()?.unwrap_or(10);
    let thr: f64 = args.get(4).map(|s| s.parse()).transpose()?.unwrap_or(0.7);
    let index = DatasetIndex::load(&data)?;
    let mut shapes = index.load_shapes(&data, Some(Split::Test))?;
    shapes.retain(|s| s.parts.len() >= 3);
    shapes.truncate(n);
    for noise in [0.0, 0.05] {
        let setting = Setting {
            noise,
            distance: if noise > 0.0 { 0.2 } else { 0.0 },
            flex: Flex::Missing(Pick::Lowest),
        };
        println!("== noise {noise}");
        for s in &shapes {
            let case = &partitions(&s.id, s.parts.len(), 0)[0];
            let p = prepare(s, case, &setting, 0)?;
            let h = p.input.hierarchy.clone().unwrap();
            let boxes = p.input.boxes();
            let errors = model.node_errors(&boxes, std::slice::from_ref(&h))?.remove(0);
            let etas = eta(&h, &errors, 0.3);
            let base = mean_internal_error(&h, &errors);
            let depth = h.depths();
            let mut line = format!(
                "{} truth {} input {} mean {:.3}:",
                s.id,
                p.truth.placed_boxes().len(),
                p.input.placed_boxes().len(),
                base
            );
            for id in h.post_order() {
                if id == h.root || matches!(h.nodes[id], Node::Leaf { .. }) {
                    continue;
                }
                let parts = h.all_parts(id).len();
                if !(2..=12).contains(&parts) {
                    continue;
                }
                let sub = CompositionModel::synthesize(&model, &boxes, &h, id)?;
                let mut trial = p.input.clone();
                let got = match splice_substructure(&mut trial, id, &sub, 0.15 * p.input.diagonal()) {
                    Ok(_) => {
                        let th = trial.hierarchy.clone().unwrap();
                        let e = model
                            .node_errors(&trial.boxes(), std::slice::from_ref(&th))?
                            .remove(0);
                        format!(
                            "{}b m{:.3}",
                            trial.placed_boxes().len(),
                            mean_internal_error(&th, &e)
                        )
                    }
                    Err(_) => "err".into(),
                };
                let mark = if etas[id] > thr { "*" } else { "" };
                line += &format!(
                    " [n{id} d{} p{parts} E{:.2} eta{:.2}{mark} -> {got}]",
                    depth[id], errors[id], etas[id]
                );
            }
            println!("{line}");
        }
    }
    Ok(())
}
