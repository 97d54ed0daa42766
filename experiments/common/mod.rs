#![allow(dead_code)] // each experiment uses part of this module
//! What the StructMerge probes share: the trials they look at.
use rand::seq::SliceRandom;
use rand::SeedableRng;
use scores::bench::merge::{prepare, Prepared, Setting};
use scores::bench::structmerge::partitions;
use scores::io::dataset::{DatasetIndex, Split};
use scores::structure::Shape;
use std::path::Path;

/// The trials `scores bench structmerge --shapes <shapes> --cases <cases>` (seed 0) runs: the
/// same seeded choice of test shapes, their first `cases` partitions, prepared under `setting`
/// (trials that cannot be prepared, e.g. a two-part shape missing a part, are left out).
pub fn trials(
    data: &Path,
    shapes: usize,
    cases: usize,
    setting: Setting,
) -> anyhow::Result<Vec<(Shape, Prepared)>> {
    let index = DatasetIndex::load(data)?;
    let mut all = index.load_shapes(data, Some(Split::Test))?;
    all.retain(|s| s.parts.len() >= 2 && s.hierarchy.is_some());
    all.sort_by(|a, b| a.id.cmp(&b.id));
    all.shuffle(&mut rand_chacha::ChaCha8Rng::seed_from_u64(0));
    all.truncate(shapes);
    let mut out = Vec::new();
    for s in all {
        for case in partitions(&s.id, s.parts.len().min(63), 0)
            .into_iter()
            .take(cases)
        {
            if let Ok(p) = prepare(&s, &case, &setting, 0) {
                out.push((s.clone(), p));
            }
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

/// The command line (program name first) when it has at least `required` arguments after the
/// program name; otherwise an error saying how to call the experiment.
pub fn args(required: usize, usage: &str) -> anyhow::Result<Vec<String>> {
    let args: Vec<String> = std::env::args().collect();
    anyhow::ensure!(
        args.len() > required,
        "usage: cargo run --release --example {usage}"
    );
    Ok(args)
}

/// The shape files of a `scores bench cross` run's `shapes/` folder whose names end in
/// `suffix` (`-output.json`, `-input.json`), sorted.
pub fn bench_shapes(dir: &str, suffix: &str) -> anyhow::Result<Vec<std::path::PathBuf>> {
    let mut files: Vec<_> = std::fs::read_dir(dir)?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.to_string_lossy().ends_with(suffix))
        .collect();
    files.sort();
    Ok(files)
}
