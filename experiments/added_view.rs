//! Pictures of flexible StructMerge merges (distance 0.2, eta_T 0.7, noise from env NOISE,
//! default 0.05): truth, input and output of eight merges (the first partition of each of the
//! first eight shapes of the bench's seeded sample) missing their lowest part (with EXACT=1: plain merges), coloured
//! by provenance (added parts blue), captioned with whether the structure was restored.
//! `cargo run --release --example added_view -- <dataset> <model> <out.png>`
mod common;
use scores::bench::merge::{structure_restored, Flex, Pick, Setting};
use scores::compose::optimize::{compose, ComposeOptions};
use scores::model::Model;
use scores::render::{render_items, RenderItem, RenderOptions, View};

fn main() -> anyhow::Result<()> {
    let args = common::args(3, "added_view -- <dataset> <model> <out.png>")?;
    let data = std::path::PathBuf::from(&args[1]);
    let model = Model::load(&args[2])?;
    let setting = Setting {
        noise: common::env_number("NOISE", 0.05),
        distance: 0.2,
        flex: if std::env::var("EXACT").is_ok() {
            Flex::Exact
        } else {
            Flex::Missing(Pick::Lowest)
        },
    };
    let opts = ComposeOptions {
        eta_threshold: 0.7,
        ..Default::default()
    };
    let mut items_store = Vec::new();
    for (_, p) in common::trials(&data, 8, 1, setting)? {
        let c = compose(&model, &p.input, &opts)?;
        let restored = structure_restored(&p, &c.shape, &c.added);
        items_store.push((
            p.truth,
            p.input,
            c.shape,
            format!("{restored} {:?}", c.changes),
            restored,
        ));
    }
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
