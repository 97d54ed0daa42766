//! Which structural changes composition keeps on flexible trials, and whether they restore
//! the true box count. `cargo run --release --example flex_changes -- <dataset> <model> [eta] [shapes]`
use rayon::prelude::*;
use scores::bench::merge::{prepare, Flex, Pick, Setting};
use scores::bench::structmerge::partitions;
use scores::compose::optimize::{compose, ComposeOptions};
use scores::io::dataset::{DatasetIndex, Split};
use scores::model::Model;
use std::collections::BTreeMap;

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let data = std::path::PathBuf::from(&args[1]);
    let model = Model::load(&args[2])?;
    let eta: f64 = args.get(3).map(|s| s.parse()).transpose()?.unwrap_or(0.7);
    let n: usize = args.get(4).map(|s| s.parse()).transpose()?.unwrap_or(100);
    let index = DatasetIndex::load(&data)?;
    let mut shapes = index.load_shapes(&data, Some(Split::Test))?;
    shapes.retain(|s| s.parts.len() >= 3);
    shapes.truncate(n);
    let opts = ComposeOptions {
        eta_threshold: eta,
        ..Default::default()
    };
    for flex in [
        Flex::Exact,
        Flex::Missing(Pick::Lowest),
        Flex::Redundant(Pick::Highest),
    ] {
        let rows: Vec<(bool, Vec<String>, Vec<String>)> = shapes
            .par_iter()
            .flat_map_iter(|s| {
                partitions(&s.id, s.parts.len(), 0)
                    .into_iter()
                    .take(2)
                    .filter_map(|case| {
                        let p = prepare(
                            s,
                            &case,
                            &Setting {
                                noise: 0.05,
                                distance: 0.2,
                                flex,
                            },
                            0,
                        )
                        .ok()?;
                        let c = compose(&model, &p.input, &opts).ok()?;
                        let ok = c.shape.placed_boxes().len() == p.truth.placed_boxes().len();
                        let kinds = c
                            .changes
                            .iter()
                            .map(|w| {
                                let w = w.split(": ").nth(1).unwrap_or(w);
                                let head = w.split(", evidence").next().unwrap_or(w);
                                let head = if head.starts_with("re-synth") {
                                    "re-synthesised"
                                } else {
                                    head
                                };
                                head.split(" part ").next().unwrap_or(head).to_string()
                                    + if head.contains("completing") {
                                        head.rsplit(' ').nth(1).unwrap_or("")
                                    } else {
                                        ""
                                    }
                            })
                            .collect();
                        let ev = c
                            .changes
                            .iter()
                            .filter_map(|w| {
                                w.split("evidence ").nth(1).map(|e| {
                                    format!(
                                        "{}{e}",
                                        if w.contains("remove") {
                                            "r"
                                        } else if w.contains("rotate") {
                                            "o"
                                        } else {
                                            "m"
                                        }
                                    )
                                })
                            })
                            .collect();
                        Some((ok, kinds, ev))
                    })
                    .collect::<Vec<_>>()
            })
            .collect();
        let mut by: BTreeMap<String, (usize, usize)> = BTreeMap::new();
        for (ok, kinds, _) in &rows {
            let key = if kinds.is_empty() {
                "none".to_string()
            } else {
                kinds.join(" + ")
            };
            let e = by.entry(key).or_default();
            e.0 += 1;
            e.1 += *ok as usize;
        }
        let restored = rows.iter().filter(|r| r.0).count();
        println!(
            "{} (eta {eta}): {} trials, count right {restored}",
            flex.name(),
            rows.len()
        );
        let mut ev: Vec<String> = rows
            .iter()
            .flat_map(|r| {
                r.2.iter()
                    .map(move |e| format!("{e}{}", if r.0 { "+" } else { "-" }))
            })
            .collect();
        ev.sort();
        println!("   evidence of kept edits: {}", ev.join(" "));
        for (k, (n, ok)) in by {
            println!("   {n:4} {k}  (count right {ok})");
        }
    }
    Ok(())
}
