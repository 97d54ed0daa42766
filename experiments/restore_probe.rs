//! Where flexible composition loses a missing part: for StructMerge merges missing their lowest
//! part (eta_T 0.7), whether the part was put back in its slot after the first iteration (the
//! structure pass, on the input as placed) and at the end; how often no adjustment was kept;
//! and how often kept parts stand in their own slots (the same test).
//! `cargo run --release --example restore_probe -- <dataset> <model> [noise] [distance]`
mod common;
use scores::bench::merge::{structure_restored, Flex, Pick, Setting, SlotFrame};
use scores::compose::optimize::{compose, ComposeOptions};
use scores::model::Model;

fn main() -> anyhow::Result<()> {
    let args = common::args(2, "restore_probe -- <dataset> <model> [noise] [distance]")?;
    let data = std::path::PathBuf::from(&args[1]);
    let model = Model::load(&args[2])?;
    let noise: f64 = args.get(3).map(|s| s.parse()).transpose()?.unwrap_or(0.05);
    let distance: f64 = args.get(4).map(|s| s.parse()).transpose()?.unwrap_or(0.2);
    let setting = Setting {
        noise,
        distance,
        flex: Flex::Missing(Pick::Lowest),
    };
    let opts = ComposeOptions {
        keep_history: true,
        keep_contact: common::env_number("CONTACT", 1.0) > 0.0,
        ..Default::default()
    };
    let trials = common::trials(&data, 100, 2, setting)?;
    let (mut added_first, mut first_ok, mut final_ok, mut both, mut stuck) = (0, 0, 0, 0, 0);
    let (mut kept, mut kept_ok) = (0, 0);
    for (_, p) in &trials {
        let c = compose(&model, &p.input, &opts)?;
        let frame = SlotFrame::fit(p, &c.shape);
        for (i, q) in c.shape.parts.iter().enumerate() {
            if q.provenance.as_ref().and_then(|v| p.truth_part(v)).is_some() {
                kept += 1;
                kept_ok += usize::from(frame.kept_in_slot(&c.shape, i));
            }
        }
        let first = &c.history[0];
        let first_added: Vec<usize> = (0..first.parts.len())
            .filter(|&i| first.parts[i].provenance.is_none())
            .collect();
        added_first += usize::from(!first_added.is_empty());
        let a = structure_restored(p, first, &first_added);
        let b = structure_restored(p, &c.shape, &c.added);
        first_ok += usize::from(a);
        final_ok += usize::from(b);
        both += usize::from(a && b);
        // No adjustment kept after the structure pass: the energy never fell below the
        // hierarchy inference's.
        if c.log
            .iter()
            .skip(1)
            .all(|l| l.energy >= l.energy_hierarchy - 1e-12)
        {
            stuck += 1;
        }
    }
    println!(
        "{} merges: part added in the structure pass {added_first}, in its slot then {first_ok}, \
         at the end {final_ok} (both {both}); no adjustment kept {stuck}; kept parts in their \
         slots at the end {:.1}%",
        trials.len(),
        100.0 * kept_ok as f64 / kept.max(1) as f64
    );
    Ok(())
}
