//! How much of a cross bench run's floating comes from a source that did not attach at all:
//! for each `pairNNN-output.json`, the boxes outside the largest contact group, and whether
//! every box of some source is among them.
//! `cargo run --release --example stray_source_probe -- <bench-out>/shapes`
mod common;
use scores::geom::contact::{shape_diagonal, ContactGraph};
use scores::io::load_shape;

fn main() -> anyhow::Result<()> {
    let dir = std::env::args()
        .nth(1)
        .ok_or_else(|| anyhow::anyhow!("usage: stray_source_probe DIR"))?;
    let files = common::bench_shapes(&dir, "-output.json")?;
    let (mut floating, mut stray, mut merges) = (0, 0, 0);
    for f in &files {
        let s = load_shape(f)?;
        let placed = s.placed_boxes();
        let boxes: Vec<_> = placed.iter().map(|b| b.obb).collect();
        let g = ContactGraph::build_abs(&boxes, 0.02 * shape_diagonal(&boxes));
        let mut comps = g.components();
        comps.sort_by_key(|c| std::cmp::Reverse(c.len()));
        let out: Vec<usize> = comps.iter().skip(1).flatten().copied().collect();
        if out.is_empty() {
            continue;
        }
        let src = |i: usize| {
            s.parts[placed[i].part]
                .provenance
                .as_ref()
                .map(|p| p.shape.clone())
        };
        let mut sources: Vec<_> = (0..boxes.len()).map(src).collect();
        sources.sort();
        sources.dedup();
        let whole: Vec<_> = sources
            .iter()
            .filter(|x| {
                (0..boxes.len())
                    .filter(|&i| &src(i) == *x)
                    .all(|i| out.contains(&i))
            })
            .collect();
        floating += out.len();
        merges += 1;
        if !whole.is_empty() {
            stray += out.len();
        }
        println!(
            "{}: {} floating, whole source floating: {:?}",
            f.display(),
            out.len(),
            whole
        );
    }
    println!("{merges} merges with floating boxes, {floating} boxes; {stray} of them in a source that floats whole");
    Ok(())
}
