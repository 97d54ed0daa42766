//! Structural-edit proposals on raw StructMerge inputs (before any adjustment): for merges
//! missing their lowest part, is a completion that lands near the missing part (within 0.25 of
//! the diagonal) among them, and is it ranked first; for exact merges, how many have any.
//! `cargo run --release --example proposal_probe -- <dataset>`; env NOISE (0.05), DIST (0.2),
//! WITHIN=1 proposes within each source as composition does on its input.
mod common;
use scores::bench::merge::{Flex, Pick, Setting};
use scores::compose::edits::{propose_completions, propose_within_groups, EditKind};

fn main() -> anyhow::Result<()> {
    let args = common::args(1, "proposal_probe -- <dataset>")?;
    let data = std::path::PathBuf::from(&args[1]);
    let noise = common::env_number("NOISE", 0.05);
    let distance = common::env_number("DIST", 0.2);
    for flex in [Flex::Missing(Pick::Lowest), Flex::Exact] {
        let trials = common::trials(
            &data,
            100,
            2,
            Setting {
                noise,
                distance,
                flex,
            },
        )?;
        let (mut any, mut near, mut first) = (0, 0, 0);
        for (_, p) in &trials {
            let reach = 0.15 * p.input.diagonal();
            let mut edits = if std::env::var("WITHIN").is_ok() {
                propose_within_groups(&p.input, reach, None)
            } else {
                propose_completions(&p.input, reach)
            };
            edits.retain(|e| e.evidence > 0.7);
            edits.sort_by(|a, b| b.evidence.total_cmp(&a.evidence));
            if edits.is_empty() {
                continue;
            }
            any += 1;
            let Some(&m) = p.missing_parts().first() else {
                continue;
            };
            let target = p.truth.parts[m].obb.center;
            let placed = p.input.placed_boxes();
            let lands = |k: usize| match edits[k].kind {
                EditKind::Complete { source, symmetry } => {
                    (symmetry.apply(&placed[source].obb, 1).center - target).norm()
                        < 0.25 * p.truth.diagonal()
                }
                EditKind::Remove { .. } | EditKind::Support { .. } => false,
            };
            if let Some(k) = (0..edits.len()).find(|&k| lands(k)) {
                near += 1;
                first += usize::from(k == 0);
            }
        }
        println!(
            "{}: {} merges, with completions {any}, one near the missing part {near}, ranked first {first}",
            flex.name(),
            trials.len()
        );
    }
    Ok(())
}
