//! Structural-edit proposals on raw StructMerge inputs (before any adjustment): for merges
//! missing their lowest part, is a completion that lands on the missing part among them, and
//! how is it ranked; for exact merges, how many completions are proposed.
//! `cargo run --release --example proposal_probe -- <dataset>`
use scores::bench::merge::{prepare, Flex, Pick, Setting};
use scores::bench::structmerge::partitions;
use scores::compose::edits::{propose, propose_within_groups, EditKind};
use scores::io::dataset::{DatasetIndex, Split};
fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let data = std::path::PathBuf::from(&args[1]);
    let index = DatasetIndex::load(&data)?;
    let mut shapes = index.load_shapes(&data, Some(Split::Test))?;
    shapes.retain(|s| s.parts.len() >= 3);
    shapes.truncate(100);
    let noise: f64 = std::env::var("NOISE")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(0.05);
    let dist: f64 = std::env::var("DIST")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(0.2);
    for flex in [Flex::Missing(Pick::Lowest), Flex::Exact] {
        let (mut trials, mut any, mut good, mut top) = (0, 0, 0, 0);
        let mut ranks = vec![];
        let mut right_hole = 0;
        for s in &shapes {
            for case in partitions(&s.id, s.parts.len(), 0).into_iter().take(2) {
                let p = prepare(
                    s,
                    &case,
                    &Setting {
                        noise,
                        distance: dist,
                        flex,
                    },
                    0,
                )?;
                trials += 1;
                let reach = 0.15 * p.input.diagonal();
                let proposed = if std::env::var("WITHIN").is_ok() {
                    propose_within_groups(&p.input, reach, None)
                } else {
                    propose(&p.input, reach)
                };
                let mut edits: Vec<_> = proposed
                    .into_iter()
                    .filter(|e| e.evidence > 0.7 && matches!(e.kind, EditKind::Complete { .. }))
                    .collect();
                edits.sort_by(|a, b| b.evidence.total_cmp(&a.evidence));
                if edits.is_empty() {
                    continue;
                }
                any += 1;
                let Some(&m) = p.missing_parts().first() else {
                    continue;
                };
                let mt = p.truth.parts[m].obb.center;
                let placed = p.input.placed_boxes();
                let d: Vec<f64> = edits
                    .iter()
                    .map(|e| match e.kind {
                        EditKind::Complete { source, symmetry } => {
                            (symmetry.apply(&placed[source].obb, 1).center - mt).norm() / p.truth.diagonal()
                        }
                        _ => f64::MAX,
                    })
                    .collect();
                // The first edit's source, mirrored as a truth box: does it land on the missing part?
                if let EditKind::Complete { source, symmetry } = edits[0].kind {
                    let sp = &placed[source];
                    if let Some(t) = p.input.parts[sp.part]
                        .provenance
                        .as_ref()
                        .and_then(|v| p.truth_part(v))
                    {
                        let img = symmetry.apply(&p.truth.parts[t].obb, 1);
                        let near = (0..p.truth.parts.len())
                            .min_by(|&a, &b| {
                                (p.truth.parts[a].obb.center - img.center)
                                    .norm()
                                    .total_cmp(&(p.truth.parts[b].obb.center - img.center).norm())
                            })
                            .unwrap();
                        if near == m {
                            right_hole += 1;
                        }
                    }
                }
                if let Some(r) = d.iter().position(|&x| x < 0.25) {
                    good += 1;
                    ranks.push(r);
                    if r == 0 {
                        top += 1;
                    }
                }
            }
        }
        println!(
            "{}: {trials} trials, with completions {any}, one near the missing part (0.25) {good}, ranked first {top}; first edit mirrors the missing part's partner {right_hole}; ranks {:?}",
            flex.name(),
            ranks
        );
    }
    Ok(())
}
