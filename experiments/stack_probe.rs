//! Stacked-slab proposals on one shape file (debugging the stacked-slab removal).
//! `cargo run --release --example stack_probe -- <shape.json>`
use scores::compose::edits::{propose_stacked, EditKind};
fn main() -> anyhow::Result<()> {
    let path = std::env::args().nth(1).expect("shape");
    let s = scores::io::json::load_shape(&path)?;
    for (i, p) in s.parts.iter().enumerate() {
        println!(
            "{i} {:?} lengths {:.3?} centre {:.3?}",
            p.provenance, p.obb.lengths, p.obb.center
        );
    }
    let mut names: Vec<String> = Vec::new();
    let source_of: Vec<usize> = s
        .parts
        .iter()
        .map(|p| {
            let n = p.provenance.as_ref().map_or(String::new(), |v| v.shape.clone());
            names.iter().position(|m| *m == n).unwrap_or_else(|| {
                names.push(n);
                names.len() - 1
            })
        })
        .collect();
    for p in 0..s.parts.len() {
        for q in 0..s.parts.len() {
            if p != q && source_of[p] != source_of[q] {
                let v = scores::geom::contact::overlap_volume(&s.parts[p].obb, &s.parts[q].obb);
                if v > 0.0 {
                    println!("overlap {p} in {q}: {:.2} of {p}", v / s.parts[p].obb.volume());
                }
            }
        }
    }
    if let Some(h) = &s.hierarchy {
        println!("{:?}", h.nodes);
    }
    for e in propose_stacked(&s, Some(&source_of), &|_, _| false) {
        if let EditKind::Remove { part } = e.kind {
            println!("remove {part} evidence {:.2}", e.evidence);
        }
    }
    Ok(())
}
