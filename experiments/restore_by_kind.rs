//! Missing-lowest StructMerge merges (eta_T 0.7) by the kind of symmetry group the missing part
//! belonged to in the truth (a mirrored pair, a rotational orbit such as a swivel base, none),
//! and whether the part was back in its slot after the structure pass and at the end.
//! `cargo run --release --example restore_by_kind -- <dataset> <model> [noise]`
mod common;
use scores::bench::merge::{structure_restored, Flex, Pick, Setting};
use scores::compose::optimize::{compose, ComposeOptions};
use scores::geom::Symmetry;
use scores::model::Model;
use scores::structure::Node;
use std::collections::BTreeMap;

fn main() -> anyhow::Result<()> {
    let args = common::args(2, "restore_by_kind -- <dataset> <model> [noise]")?;
    let data = std::path::PathBuf::from(&args[1]);
    let model = Model::load(&args[2])?;
    let noise: f64 = args.get(3).map(|s| s.parse()).transpose()?.unwrap_or(0.0);
    let setting = Setting {
        noise,
        distance: 0.2,
        flex: Flex::Missing(Pick::Lowest),
    };
    let opts = ComposeOptions {
        keep_history: true,
        ..Default::default()
    };
    // kind -> (merges, in slot after the structure pass, at the end)
    let mut counts: BTreeMap<&str, (usize, usize, usize)> = BTreeMap::new();
    for (_, p) in common::trials(&data, 100, 2, setting)? {
        let h = p.truth.hierarchy.as_ref().expect("truths have hierarchies");
        let missing = p.missing_parts();
        let kind = h
            .nodes
            .iter()
            .find_map(|n| match n {
                Node::Sym {
                    child,
                    symmetry,
                    copies,
                } if missing
                    .iter()
                    .any(|m| copies.contains(m) || h.all_parts(*child).contains(m)) =>
                {
                    Some(match symmetry {
                        Symmetry::Reflect { .. } => "mirrored pair",
                        Symmetry::Rotate { .. } => "rotational orbit",
                        Symmetry::Translate { .. } => "translation",
                    })
                }
                _ => None,
            })
            .unwrap_or("no group");
        let c = compose(&model, &p.input, &opts)?;
        let first = &c.history[0];
        let added: Vec<usize> = (0..first.parts.len())
            .filter(|&i| first.parts[i].provenance.is_none())
            .collect();
        let e = counts.entry(kind).or_default();
        e.0 += 1;
        e.1 += usize::from(structure_restored(&p, first, &added));
        e.2 += usize::from(structure_restored(&p, &c.shape, &c.added));
    }
    println!("| missing part's group | merges | in its slot after the structure pass | at the end |\n|---|---|---|---|");
    for (kind, (n, first, end)) in counts {
        println!("| {kind} | {n} | {first} | {end} |");
    }
    Ok(())
}
