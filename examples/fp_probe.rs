use scores::bench::merge::{prepare, Flex, Pick, Setting};
use scores::bench::structmerge::partitions;
use scores::compose::optimize::{compose, ComposeOptions};
use scores::io::dataset::{DatasetIndex, Split};
use scores::model::Model;
fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let data = std::path::PathBuf::from(&args[1]);
    let model = Model::load(&args[2])?;
    let flex = if args[3] == "exact" {
        Flex::Exact
    } else {
        Flex::Missing(Pick::Lowest)
    };
    let index = DatasetIndex::load(&data)?;
    let mut shapes = index.load_shapes(&data, Some(Split::Test))?;
    shapes.retain(|s| s.parts.len() >= 3);
    shapes.truncate(60);
    let opts = ComposeOptions {
        eta_threshold: 0.7,
        ..Default::default()
    };
    for s in &shapes {
        for case in partitions(&s.id, s.parts.len(), 0).into_iter().take(2) {
            let p = prepare(
                s,
                &case,
                &Setting {
                    noise: 0.05,
                    distance: 0.2,
                    flex,
                },
                0,
            )?;
            let c = compose(&model, &p.input, &opts)?;
            if c.added.is_empty() {
                continue;
            }
            let d = p.truth.diagonal();
            let truth: Vec<_> = p.truth.placed_boxes().iter().map(|b| b.obb).collect();
            let outb: Vec<_> = c.shape.placed_boxes().iter().map(|b| b.obb).collect();
            for &a in &c.added {
                let b = c.shape.parts[a].obb;
                let nt = truth
                    .iter()
                    .map(|t| b.corner_distance(t))
                    .fold(f64::MAX, f64::min)
                    / d;
                let no = outb
                    .iter()
                    .filter(|o| **o != b)
                    .map(|o| b.corner_distance(o))
                    .fold(f64::MAX, f64::min)
                    / d;
                let lowest = b.corners().iter().map(|c| c.y).fold(f64::MAX, f64::min);
                let floor = truth
                    .iter()
                    .flat_map(|t| t.corners())
                    .map(|c| c.y)
                    .fold(f64::MAX, f64::min);
                println!("{} {:?} truth-near {nt:.2} out-near {no:.2} len ({:.2},{:.2},{:.2}) c ({:.2},{:.2},{:.2}) above-floor {:.2} | {}", s.id, flex, b.lengths.x, b.lengths.y, b.lengths.z, b.center.x, b.center.y, b.center.z, (lowest - floor) / d, c.changes.join("; "));
            }
        }
    }
    Ok(())
}
