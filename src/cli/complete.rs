//! `scores complete`: scan completion. Fits a box to each segment of a labelled point scan,
//! then composes the boxes like `scores compose` does with one source.

use crate::cli::ModelArg;
use anyhow::Context;
use scores::apps::scan::{boxes_from_scan, read_scan};
use scores::compose::optimize::ComposeOptions;
use scores::io::save_shape;
use scores::jobs::compose::SourceSpec;
use scores::jobs::compose::{run as run_job, ComposeJob};
use scores::model::Model;
use std::path::PathBuf;

/// The options `scores complete` and `scores bench scan` share.
#[derive(clap::Args)]
pub struct CompletionArgs {
    #[command(flatten)]
    pub model: ModelArg,
    /// Re-synthesis threshold (1 = only rectify the fitted boxes, never add or remove parts).
    #[arg(long, default_value_t = 0.7)]
    pub eta: f64,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Let local adjustment move the scanned boxes too (the paper's rectification; on synthetic
    /// scans it moves accurate boxes away, see docs/results.md).
    #[arg(long)]
    pub rectify: bool,
    /// Re-synthesis candidates from the decoder per iteration (0: structural edits only).
    #[arg(long, default_value_t = 0)]
    pub synthesis_candidates: usize,
    /// Replace the results of an earlier run in the output folder.
    #[arg(long)]
    pub force: bool,
}

impl CompletionArgs {
    /// Composition options for a scan (checked).
    pub fn options(&self) -> anyhow::Result<ComposeOptions> {
        anyhow::ensure!(
            self.eta.is_finite() && self.eta >= 0.0,
            "--eta must be a number >= 0"
        );
        Ok(ComposeOptions {
            eta_threshold: self.eta,
            seed: self.seed,
            adjust: self.rectify,
            synthesis_candidates: self.synthesis_candidates,
            ..Default::default()
        })
    }
}

#[derive(clap::Args)]
pub struct Args {
    /// The scan: a text file of `x y z label` lines (label = segment).
    #[arg(long)]
    scan: PathBuf,
    #[command(flatten)]
    common: CompletionArgs,
    /// Category of the scanned shape (the model's when omitted).
    #[arg(long)]
    category: Option<String>,
    /// Segments with fewer points are left out.
    #[arg(long, default_value_t = 20)]
    min_points: usize,
    #[arg(long, default_value_t = 20)]
    iterations: usize,
    /// Scale the fitted boxes so their bounding diagonal has this length (the model's data's).
    #[arg(long)]
    scale_to: Option<f64>,
    /// Turn the scan about the up axis to where the model finds it most plausible.
    #[arg(long)]
    auto_orient: bool,
    /// Dataset folder whose part meshes fill the boxes (none: boxes only).
    #[arg(long)]
    parts_db: Option<PathBuf>,
    /// Skip before_after.png and log.png (for batch use).
    #[arg(long)]
    no_pictures: bool,
    /// Output folder: scan_boxes.json (the fitted boxes) and what `scores compose` writes.
    #[arg(short, long)]
    out: PathBuf,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let options = ComposeOptions {
        iterations: args.iterations,
        ..args.common.options()?
    };
    let scan = read_scan(&args.scan)?;
    let id = args
        .scan
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "scan".into());
    let (mut boxes, skipped) = boxes_from_scan(&scan, &id, args.min_points)
        .with_context(|| format!("fitting boxes to {}", args.scan.display()))?;
    let category = match args.category {
        Some(c) => Some(c),
        None => Model::open(&args.common.model.dir)
            .with_context(|| format!("loading the model {}", args.common.model.dir.display()))?
            .config
            .category
            .clone(),
    };
    boxes.category = category;
    // The fitted boxes are the composition's source: they go to a scratch file and, with the
    // results, into the output folder once the whole job is done.
    boxes.validate()?;
    let scratch = tempfile_for("scan_boxes.json")?;
    let fitted = scratch.path.clone();
    save_shape(&boxes, &fitted)?;
    println!(
        "{} points, {} segments -> {} boxes{}",
        scan.points.len(),
        boxes.parts.len() + skipped.len(),
        boxes.parts.len(),
        if skipped.is_empty() {
            String::new()
        } else {
            format!(
                " (segments {skipped:?} have fewer than {} points)",
                args.min_points
            )
        }
    );
    // Composition centres its sources; the offset puts the result back in the scan's frame.
    let (lo, hi) = boxes.bounds();
    let job = ComposeJob {
        model_dir: args.common.model.dir,
        sources: vec![SourceSpec {
            path: fitted.clone(),
            parts: None,
        }],
        offsets: if args.scale_to.is_none() {
            vec![(0, (lo + hi) * 0.5)]
        } else {
            vec![]
        },
        options,
        out_dir: args.out.clone(),
        overwrite: args.common.force,
        any_category: false,
        scale_to: args.scale_to,
        parts_db: args.parts_db,
        docking: true,
        rotations: vec![],
        auto_orient: args.auto_orient,
        pictures: !args.no_pictures,
        extra_files: vec![(
            "scan_boxes.json".into(),
            std::fs::read(&fitted).with_context(|| format!("reading {}", fitted.display()))?,
        )],
    };
    let (_, report) = run_job(&job).map_err(crate::cli::job_error)?;
    println!(
        "completed {} boxes into {} parts ({} added, {} removed) in {} iterations; results in {}",
        report.input_parts,
        report.output_parts,
        report.added.len(),
        report.removed.len(),
        report.iterations,
        args.out.display()
    );
    for c in &report.changes {
        println!("  {c}");
    }
    Ok(())
}

/// A file in the system's temporary folder, removed when dropped.
struct ScratchFile {
    path: std::path::PathBuf,
}

impl Drop for ScratchFile {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.path);
    }
}

fn tempfile_for(name: &str) -> anyhow::Result<ScratchFile> {
    use std::time::{SystemTime, UNIX_EPOCH};
    let nanos = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.subsec_nanos());
    let dir = std::env::temp_dir();
    let path = dir.join(format!("scores-{}-{nanos}-{name}", std::process::id()));
    Ok(ScratchFile { path })
}
