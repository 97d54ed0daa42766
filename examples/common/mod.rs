//! What the StructMerge probes share: the trials they look at.
use scores::bench::merge::{prepare, Prepared, Setting};
use scores::bench::structmerge::partitions;
use scores::io::dataset::{DatasetIndex, Split};
use scores::structure::Shape;
use std::path::Path;

/// The first `cases` partitions of each of the first `shapes` test shapes of three or more
/// parts (in id order), prepared under `setting` with seed 0.
pub fn trials(
    data: &Path,
    shapes: usize,
    cases: usize,
    setting: Setting,
) -> anyhow::Result<Vec<(Shape, Prepared)>> {
    let index = DatasetIndex::load(data)?;
    let mut all = index.load_shapes(data, Some(Split::Test))?;
    all.retain(|s| s.parts.len() >= 3);
    all.truncate(shapes);
    let mut out = Vec::new();
    for s in all {
        for case in partitions(&s.id, s.parts.len(), 0).into_iter().take(cases) {
            let p = prepare(&s, &case, &setting, 0)?;
            out.push((s.clone(), p));
        }
    }
    Ok(out)
}

/// A number from the environment variable `name`, else `default`.
#[allow(dead_code)]
pub fn env_number(name: &str, default: f64) -> f64 {
    std::env::var(name)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}
