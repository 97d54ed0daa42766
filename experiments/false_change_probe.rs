//! Which structural changes composition makes on exact StructMerge merges (nothing to add or
//! remove): each change printed with the trial, to trace false changes.
//! `cargo run --release --example false_change_probe -- <dataset> <model> [noise]`
mod common;
use scores::bench::merge::{structure_restored, Flex, Setting};
use scores::compose::optimize::{compose, ComposeOptions};
use scores::model::Model;

fn main() -> anyhow::Result<()> {
    let args = common::args(2, "false_change_probe -- <dataset> <model> [noise]")?;
    let data = std::path::PathBuf::from(&args[1]);
    let model = Model::load(&args[2])?;
    let noise: f64 = args.get(3).map(|s| s.parse()).transpose()?.unwrap_or(0.05);
    let setting = Setting {
        noise,
        distance: 0.2,
        flex: Flex::Exact,
    };
    let opts = ComposeOptions {
        keep_contact: true,
        ..Default::default()
    };
    let trials = common::trials(&data, 100, 2, setting)?;
    let mut changed = 0;
    for (s, p) in &trials {
        let c = compose(&model, &p.input, &opts)?;
        if !structure_restored(p, &c.shape, &c.added) {
            changed += 1;
            println!("{} parts {}: {:?}", s.id, p.input.parts.len(), c.changes);
            let stacked = scores::compose::edits::propose_stacked(&p.input, None, &|_, _| false);
            for e in stacked {
                if let scores::compose::edits::EditKind::Remove { part } = e.kind {
                    let b = p.input.parts[part].obb;
                    println!(
                        "   stacked/buried {part} ev {:.2} lengths {:.3?} centre {:.3?}",
                        e.evidence, b.lengths, b.center
                    );
                }
            }
        }
    }
    println!("changed {changed} of {}", trials.len());
    Ok(())
}
