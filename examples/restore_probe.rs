//! Where flexible composition loses a missing part: for StructMerge merges missing their lowest
//! part (eta_T 0.7), whether the part was put back in its slot after the first iteration (the
//! structure pass, on the input as placed) and at the end; and how often adjustment was kept.
//! `cargo run --release --example restore_probe -- <dataset> <model> [noise] [distance]`
use scores::bench::merge::{prepare, structure_restored, Flex, Pick, Setting, SlotFrame};
use scores::bench::structmerge::partitions;
use scores::compose::optimize::{compose, ComposeOptions};
use scores::io::dataset::{DatasetIndex, Split};
use scores::model::Model;
fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let data = std::path::PathBuf::from(&args[1]);
    let model = Model::load(&args[2])?;
    let noise: f64 = args.get(3).map(|s| s.parse()).transpose()?.unwrap_or(0.05);
    let distance: f64 = args.get(4).map(|s| s.parse()).transpose()?.unwrap_or(0.2);
    let index = DatasetIndex::load(&data)?;
    let mut shapes = index.load_shapes(&data, Some(Split::Test))?;
    shapes.retain(|s| s.parts.len() >= 3);
    shapes.truncate(100);
    let opts = ComposeOptions {
        keep_history: true,
        ..Default::default()
    };
    let (mut n, mut first_ok, mut final_ok, mut both, mut added_first, mut stuck) = (0, 0, 0, 0, 0, 0);
    let (mut kept, mut kept_ok, mut shown) = (0, 0, 0);
    for s in &shapes {
        for case in partitions(&s.id, s.parts.len(), 0).into_iter().take(2) {
            let p = prepare(
                s,
                &case,
                &Setting {
                    noise,
                    distance,
                    flex: Flex::Missing(Pick::Lowest),
                },
                0,
            )?;
            let c = compose(&model, &p.input, &opts)?;
            n += 1;
            let frame = SlotFrame::fit(&p, &c.shape);
            for q in &c.shape.parts {
                if let Some(t) = q.provenance.as_ref().and_then(|v| p.truth_part(v)) {
                    kept += 1;
                    kept_ok += frame.in_slot(&q.obb.center, t) as usize;
                }
            }
            let first = &c.history[0];
            let first_added: Vec<usize> = (0..first.parts.len())
                .filter(|&i| first.parts[i].provenance.is_none())
                .collect();
            if !first_added.is_empty() {
                added_first += 1;
            }
            let a = structure_restored(&p, first, &first_added);
            let b = structure_restored(&p, &c.shape, &c.added);
            if a && !b && std::env::var("SHOW").is_ok() && shown < 2 {
                shown += 1;
                let fmt = |h: &scores::structure::Hierarchy| {
                    fn go(h: &scores::structure::Hierarchy, id: usize) -> String {
                        match &h.nodes[id] {
                            scores::structure::Node::Leaf { part } => format!("{part}"),
                            scores::structure::Node::Adj { left, right } => {
                                format!("({} {})", go(h, *left), go(h, *right))
                            }
                            scores::structure::Node::Sym { child, copies, .. } => {
                                format!("S[{} | {:?}]", go(h, *child), copies)
                            }
                        }
                    }
                    go(h, h.root)
                };
                let name = |sh: &scores::structure::Shape| {
                    sh.parts
                        .iter()
                        .map(|q| {
                            q.provenance
                                .as_ref()
                                .and_then(|v| p.truth_part(v))
                                .map_or("new".to_string(), |t| format!("t{t}"))
                        })
                        .collect::<Vec<_>>()
                };
                println!("{}: truth {}", s.id, fmt(p.truth.hierarchy.as_ref().unwrap()));
                println!(
                    "  first {} parts {:?}",
                    fmt(first.hierarchy.as_ref().unwrap()),
                    name(first)
                );
                println!(
                    "  final {} parts {:?} {:?}",
                    fmt(c.shape.hierarchy.as_ref().unwrap()),
                    name(&c.shape),
                    c.changes
                );
                println!(
                    "  energies {:.3} {}",
                    c.initial_energy,
                    c.log
                        .iter()
                        .map(|l| format!("{:.3}/{:.3}", l.energy_hierarchy, l.energy))
                        .collect::<Vec<_>>()
                        .join(" ")
                );
            }
            first_ok += a as usize;
            final_ok += b as usize;
            both += (a && b) as usize;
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
    }
    println!("{n} merges: part added in the structure pass {added_first}, in its slot then {first_ok}, at the end {final_ok} (both {both}); no adjustment kept {stuck}; kept parts in their slots at the end {:.1}%", 100.0 * kept_ok as f64 / kept as f64);
    Ok(())
}
