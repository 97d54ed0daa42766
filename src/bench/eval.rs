//! Scoring any set of shapes against ground truth (`scores eval`): our outputs or another
//! system's, in any format [`crate::io::any::load_any`] reads, with the StructMerge merge error
//! and the assembly metrics ([`crate::bench::assembly`]). Formats: [`crate::io::any`].
//!
//! Pairing: a predicted file goes with the truth file of the same name (stem); failing that,
//! with the truth shape its parts' provenance names most often; a single prediction against a
//! single truth pairs regardless of names.

use super::assembly::{assembly_scores, AssemblyOptions, AssemblyScores, Geometry};
use super::merge::{score, MergeScore};
use crate::error::{Error, Result};
use crate::io::any::load_any;
use crate::io::dataset::{DatasetIndex, INDEX_FILE};
use crate::structure::Shape;
use serde::Serialize;
use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};

/// Most shapes one side of an evaluation may hold.
pub const MAX_EVAL_SHAPES: usize = 100_000;

/// How to evaluate.
#[derive(Debug, Clone, Copy, Default)]
pub struct EvalOptions {
    /// Sample counts and thresholds.
    pub metrics: AssemblyOptions,
    /// Compare part meshes where shapes have them (otherwise boxes only).
    pub use_meshes: bool,
}

/// A shape read for evaluation, with where it came from.
#[derive(Debug, Clone)]
pub struct Loaded {
    /// Name used for pairing: the file stem, or the dataset entry's id.
    pub key: String,
    /// The file read.
    pub file: PathBuf,
    /// The shape.
    pub shape: Shape,
    /// Part meshes a mesh format carried in the file ([`crate::io::any::AnyShape::meshes`]).
    pub meshes: Option<Vec<Option<crate::geom::Mesh>>>,
}

/// One predicted shape scored against its truth.
#[derive(Debug, Clone, Serialize)]
pub struct EvalPair {
    /// The predicted file.
    pub pred: String,
    /// The truth file.
    pub truth: String,
    /// StructMerge merge error ([`crate::bench::merge::score`]).
    pub merge: MergeScore,
    /// Assembly metrics.
    pub assembly: AssemblyScores,
}

/// Means over the pairs.
#[derive(Debug, Clone, Serialize)]
pub struct EvalSummary {
    /// Pairs scored.
    pub pairs: usize,
    /// Predicted shapes with no truth.
    pub unpaired_predictions: Vec<String>,
    /// Truth shapes no prediction was paired with.
    pub unpaired_truths: usize,
    /// Mean merge error.
    pub merge_error: f64,
    /// Mean shape Chamfer distance.
    pub scd: f64,
    /// Mean box Chamfer distance.
    pub box_chamfer: f64,
    /// Mean part accuracy.
    pub part_accuracy: f64,
    /// Mean connectivity accuracy over the pairs whose truth has contacts (NaN when none).
    pub connectivity_accuracy: f64,
    /// The metric settings.
    pub options: AssemblyOptions,
    /// Whether part meshes were compared.
    pub use_meshes: bool,
}

/// The result of [`evaluate`].
#[derive(Debug, Clone, Serialize)]
pub struct EvalReport {
    /// The means.
    pub summary: EvalSummary,
    /// Every pair.
    pub pairs: Vec<EvalPair>,
}

/// Reads the shapes at `path`: one file, a dataset folder (its `index.json`), or a folder of
/// shape files (every file whose extension [`load_any`] reads, not recursing).
pub fn load_shapes(path: &Path) -> Result<Vec<Loaded>> {
    let stem = |p: &Path| {
        p.file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default()
    };
    if path.is_file() {
        return Ok(vec![loaded(stem(path), path.to_path_buf())?]);
    }
    if !path.is_dir() {
        return Err(Error::invalid(
            path.display().to_string(),
            "does not exist (want a shape file, a dataset folder or a folder of shape files)",
        ));
    }
    if path.join(INDEX_FILE).is_file() {
        let index = DatasetIndex::load(path)?;
        return index
            .entries(None)
            .map(|e| loaded(e.id.clone(), path.join(&e.file)))
            .collect();
    }
    let mut files: Vec<PathBuf> = std::fs::read_dir(path)
        .map_err(|e| Error::io(path, e))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.is_file() && crate::io::reads_shape_format(p))
        .collect();
    files.sort();
    if files.len() > MAX_EVAL_SHAPES {
        return Err(Error::invalid(
            path.display().to_string(),
            format!("holds {} shape files, more than {MAX_EVAL_SHAPES}", files.len()),
        ));
    }
    files.into_iter().map(|file| loaded(stem(&file), file)).collect()
}

fn loaded(key: String, file: PathBuf) -> Result<Loaded> {
    let any = load_any(&file)?;
    Ok(Loaded {
        key,
        file,
        shape: any.shape,
        meshes: any.meshes,
    })
}

/// The truth shape id a prediction's parts name most often in their provenance.
fn provenance_source(shape: &Shape) -> Option<&str> {
    let mut counts: BTreeMap<&str, usize> = BTreeMap::new();
    for p in &shape.parts {
        if let Some(v) = &p.provenance {
            *counts.entry(v.shape.as_str()).or_default() += 1;
        }
    }
    counts.into_iter().max_by_key(|(_, n)| *n).map(|(s, _)| s)
}

fn geometry(l: &Loaded, use_meshes: bool) -> Result<Geometry> {
    if let (true, Some(meshes)) = (use_meshes, &l.meshes) {
        return Ok(Geometry::from_part_meshes(&l.shape, meshes));
    }
    if use_meshes && l.shape.parts.iter().any(|p| p.mesh.is_some()) {
        let folder = l.file.parent().unwrap_or(Path::new("."));
        Geometry::load(&l.shape, folder)
    } else {
        Ok(Geometry::boxes(&l.shape))
    }
}

/// Scores every prediction at `pred` against its truth at `truth` (see the module docs).
pub fn evaluate(pred: &Path, truth: &Path, opts: &EvalOptions) -> Result<EvalReport> {
    opts.metrics.validate()?;
    let preds = load_shapes(pred)?;
    let truths = load_shapes(truth)?;
    if preds.is_empty() {
        return Err(Error::invalid(pred.display().to_string(), "holds no shape files"));
    }
    if truths.is_empty() {
        return Err(Error::invalid(
            truth.display().to_string(),
            "holds no shape files",
        ));
    }
    let by_key: HashMap<&str, usize> = truths
        .iter()
        .enumerate()
        .map(|(i, t)| (t.key.as_str(), i))
        .collect();
    let by_id: HashMap<&str, usize> = truths
        .iter()
        .enumerate()
        .map(|(i, t)| (t.shape.id.as_str(), i))
        .collect();
    let mut pairs = Vec::new();
    let mut unpaired = Vec::new();
    let mut used = vec![false; truths.len()];
    for p in &preds {
        let t = by_key
            .get(p.key.as_str())
            .or_else(|| provenance_source(&p.shape).and_then(|s| by_id.get(s)))
            .copied()
            .or((preds.len() == 1 && truths.len() == 1).then_some(0));
        let Some(t) = t else {
            unpaired.push(p.file.display().to_string());
            continue;
        };
        used[t] = true;
        let tr = &truths[t];
        let assembly = assembly_scores(
            &p.shape,
            &geometry(p, opts.use_meshes)?,
            &tr.shape,
            &geometry(tr, opts.use_meshes)?,
            &opts.metrics,
        )
        .map_err(|e| {
            Error::invalid(
                format!("{} against {}", p.file.display(), tr.file.display()),
                e.to_string(),
            )
        })?;
        pairs.push(EvalPair {
            pred: p.file.display().to_string(),
            truth: tr.file.display().to_string(),
            merge: score(&p.shape, &tr.shape),
            assembly,
        });
    }
    if pairs.is_empty() {
        return Err(Error::invalid(
            pred.display().to_string(),
            format!(
                "no prediction could be paired with a truth shape in {} (by file name or provenance)",
                truth.display()
            ),
        ));
    }
    let n = pairs.len() as f64;
    let mean = |f: &dyn Fn(&EvalPair) -> f64| pairs.iter().map(f).sum::<f64>() / n;
    let cas: Vec<f64> = pairs
        .iter()
        .filter_map(|p| p.assembly.connectivity_accuracy)
        .collect();
    let summary = EvalSummary {
        pairs: pairs.len(),
        unpaired_predictions: unpaired,
        unpaired_truths: used.iter().filter(|u| !**u).count(),
        merge_error: mean(&|p| p.merge.error),
        scd: mean(&|p| p.assembly.scd),
        box_chamfer: mean(&|p| p.assembly.box_chamfer),
        part_accuracy: mean(&|p| p.assembly.part_accuracy),
        connectivity_accuracy: if cas.is_empty() {
            f64::NAN
        } else {
            cas.iter().sum::<f64>() / cas.len() as f64
        },
        options: opts.metrics,
        use_meshes: opts.use_meshes,
    };
    Ok(EvalReport { summary, pairs })
}

/// One CSV row per pair.
pub fn to_csv(report: &EvalReport) -> String {
    let mut s = String::from(
        "pred,truth,merge_error,truth_boxes,output_boxes,missing,extra,scd,box_chamfer,part_accuracy,connectivity_accuracy,contacts\n",
    );
    for p in &report.pairs {
        let a = &p.assembly;
        s.push_str(&format!(
            "{},{},{:.6},{},{},{},{},{:.6},{:.6},{:.4},{},{}\n",
            csv_field(&p.pred),
            csv_field(&p.truth),
            p.merge.error,
            p.merge.truth_boxes,
            p.merge.output_boxes,
            p.merge.missing,
            p.merge.extra,
            a.scd,
            a.box_chamfer,
            a.part_accuracy,
            a.connectivity_accuracy
                .map_or(String::new(), |c| format!("{c:.4}")),
            a.contacts
        ));
    }
    s
}

fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

/// Bar chart of the per-pair part and connectivity accuracy, as shares of pairs in ten bins.
pub fn chart(report: &EvalReport) -> Result<crate::render::RgbImage> {
    let mut chart = crate::plot::BarChart::new(format!(
        "scores eval: {} pairs (mean SCD {:.5})",
        report.summary.pairs, report.summary.scd
    ));
    chart.y_label = "share of pairs".into();
    chart.categories = (0..10)
        .map(|b| format!("{:.1}-{:.1}", b as f64 / 10.0, (b + 1) as f64 / 10.0))
        .collect();
    let histogram = |values: Vec<f64>| {
        let mut bins = vec![0.0; 10];
        let n = values.len().max(1) as f64;
        for v in values {
            bins[((v * 10.0).floor().max(0.0) as usize).min(9)] += 1.0 / n;
        }
        bins
    };
    chart.series.push(crate::plot::BarSeries::new(
        "part accuracy",
        histogram(report.pairs.iter().map(|p| p.assembly.part_accuracy).collect()),
    ));
    chart.series.push(crate::plot::BarSeries::new(
        "connectivity accuracy",
        histogram(
            report
                .pairs
                .iter()
                .filter_map(|p| p.assembly.connectivity_accuracy)
                .collect(),
        ),
    ));
    chart.render()
}
