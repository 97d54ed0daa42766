//! Pictures of flexible StructMerge merges (distance 0.2, eta_T 0.7, noise from env NOISE,
//! default 0.05): truth, input and output of the first eight merges (first partition of each
//! test shape) missing their lowest part (with EXACT=1: plain merges), coloured by provenance
//! (added parts blue), captioned with whether the structure was restored.
//! `cargo run --release --example added_view -- <dataset> <model> <out.png>`
use scores::bench::merge::{prepare, Flex, Pick, Setting};
use scores::bench::structmerge::partitions;
use scores::compose::optimize::{compose, ComposeOptions};
use scores::io::dataset::{DatasetIndex, Split};
use scores::model::Model;
use scores::render::View;
use scores::render::{render_items, RenderItem, RenderOptions};
fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let data = std::path::PathBuf::from(&args[1]);
    let model = Model::load(&args[2])?;
    let index = DatasetIndex::load(&data)?;
    let mut shapes = index.load_shapes(&data, Some(Split::Test))?;
    shapes.retain(|s| s.parts.len() >= 3);
    shapes.truncate(30);
    let opts = ComposeOptions {
        eta_threshold: 0.7,
        ..Default::default()
    };
    let mut items_store = Vec::new();
    for s in &shapes {
        for case in partitions(&s.id, s.parts.len(), 0).into_iter().take(1) {
            let p = prepare(
                s,
                &case,
                &Setting {
                    noise: std::env::var("NOISE")
                        .ok()
                        .and_then(|v| v.parse().ok())
                        .unwrap_or(0.05),
                    distance: 0.2,
                    flex: if std::env::var("EXACT").is_ok() {
                        Flex::Exact
                    } else {
                        Flex::Missing(Pick::Lowest)
                    },
                },
                0,
            )?;
            let c = compose(&model, &p.input, &opts)?;
            let restored = scores::bench::merge::structure_restored(&p, &c.shape, &c.added);
            items_store.push((
                p.truth.clone(),
                p.input.clone(),
                c.shape.clone(),
                format!("{restored} {:?}", c.changes),
                restored,
            ));
        }
    }
    items_store.truncate(8);
    let mut ro = RenderOptions::gallery(vec![View::ThreeQuarter, View::Top]);
    ro.color_by = scores::render::ColorBy::Provenance { sources: vec![] };
    let mut tiles = Vec::new();
    for (t, i, o, ch, restored) in &items_store {
        let mut items = Vec::new();
        println!("{} {}", t.id, ch);
        items.push(RenderItem {
            caption: Some(format!("{} truth", t.id)),
            ..RenderItem::new(t, None)
        });
        items.push(RenderItem {
            caption: Some("input".into()),
            ..RenderItem::new(i, None)
        });
        items.push(RenderItem {
            caption: Some(
                if *restored {
                    "output: restored"
                } else {
                    "output: not restored"
                }
                .into(),
            ),
            ..RenderItem::new(o, None)
        });
        tiles.push(render_items(&items, &ro)?);
    }
    let img = scores::render::grid(&tiles, 4).unwrap();
    scores::render::save_png(&img, std::path::Path::new(&args[3]))?;
    Ok(())
}
