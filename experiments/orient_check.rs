//! How often `--auto-orient` keeps a dataset's own orientation: for each shape, the turn about
//! the up axis the model finds most plausible (0 = as stored).
//! `cargo run --release --example orient_check -- <dataset> <model> [shapes] [diagonal]`

mod common;

use scores::io::dataset::DatasetIndex;
use scores::jobs::compose::orient_by_prior;
use scores::model::Model;
use std::collections::BTreeMap;

fn main() -> anyhow::Result<()> {
    let args = common::args(2, "orient_check -- <dataset> <model> [shapes] [diagonal]")?;
    let data = std::path::PathBuf::from(&args[1]);
    let model = Model::load(&args[2])?;
    let n: usize = args.get(3).map(|s| s.parse()).transpose()?.unwrap_or(100);
    let diagonal: Option<f64> = args.get(4).map(|s| s.parse()).transpose()?;
    let index = DatasetIndex::load(&data)?;
    let mut shapes = index.load_shapes(&data, None)?;
    if let Some(cat) = &model.config.category {
        shapes.retain(|s| s.category.as_deref().is_none_or(|c| c == cat));
    }
    shapes.truncate(n);
    let mut turns: BTreeMap<i64, usize> = BTreeMap::new();
    for s in &shapes {
        let scale = diagonal.map_or(1.0, |d| d / s.diagonal().max(1e-12));
        let (_, degrees) = orient_by_prior(&model, s, scale)?;
        *turns.entry(degrees as i64).or_default() += 1;
    }
    println!("{} shapes; chosen turn (degrees): {turns:?}", shapes.len());
    Ok(())
}
