//! Where the interpenetration of composed shapes comes from: for each `pairNNN-output.json` of a
//! `scores bench cross` run, the overlap volume within one source's parts and across sources,
//! each over the total box volume (the scorecard's interpenetration is their sum).
//! `cargo run --release --example overlap_probe -- <bench-out>/shapes`
mod common;
use scores::geom::contact::overlap_volume;
use scores::io::load_shape;

fn main() -> anyhow::Result<()> {
    let dir = std::env::args()
        .nth(1)
        .ok_or_else(|| anyhow::anyhow!("usage: overlap_probe DIR"))?;
    let files = common::bench_shapes(&dir, &std::env::var("SUFFIX").unwrap_or("-output.json".into()))?;
    let (mut within_sum, mut across_sum) = (0.0, 0.0);
    let mut buckets = [0.0f64; 3];
    for f in &files {
        let s = load_shape(f)?;
        let placed = s.placed_boxes();
        let src = |i: usize| {
            s.parts[placed[i].part]
                .provenance
                .as_ref()
                .map(|p| p.shape.clone())
        };
        let total: f64 = placed.iter().map(|b| b.obb.volume()).sum();
        let (mut within, mut across) = (0.0, 0.0);
        for i in 0..placed.len() {
            for j in i + 1..placed.len() {
                let v = overlap_volume(&placed[i].obb, &placed[j].obb) / total;
                if src(i) == src(j) {
                    within += v;
                } else {
                    across += v;
                    if v > 0.005 {
                        let (a, b) = (&placed[i].obb, &placed[j].obb);
                        let inside = overlap_volume(a, b) / a.volume().min(b.volume());
                        println!(
                            "  across {v:.4}: parts {} and {}, {:.0}% of the smaller inside (volume ratio {:.2})",
                            placed[i].part,
                            placed[j].part,
                            100.0 * inside,
                            a.volume().min(b.volume()) / a.volume().max(b.volume())
                        );
                        let bucket = if inside >= 0.7 {
                            0
                        } else if inside >= 0.4 {
                            1
                        } else {
                            2
                        };
                        buckets[bucket] += v;
                    }
                }
            }
        }
        within_sum += within;
        across_sum += across;
        if across > 0.02 {
            println!(
                "{} within {within:.4} across {across:.4}",
                f.file_name().unwrap().to_string_lossy()
            );
        }
    }
    let n = files.len().max(1) as f64;
    println!(
        "across overlaps over 0.005, by the share of the smaller part inside: >=70% {:.4}, 40-70% {:.4}, <40% {:.4}",
        buckets[0] / n,
        buckets[1] / n,
        buckets[2] / n
    );
    println!(
        "{} shapes: within {:.4} across {:.4}",
        files.len(),
        within_sum / n,
        across_sum / n
    );
    Ok(())
}
