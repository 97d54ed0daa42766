//! `scores eval`: score predicted shapes against ground truth.

use scores::bench::assembly::AssemblyOptions;
use scores::bench::eval::{chart, evaluate, to_csv, EvalOptions};
use scores::io::staged::{ReplaceRule, StagedDir};
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct Args {
    /// Predicted shapes: a shape file, a dataset folder or a folder of shape files.
    #[arg(long)]
    pred: PathBuf,
    /// Ground-truth shapes, the same way; paired with the predictions by file name, else by
    /// the provenance of their parts.
    #[arg(long)]
    truth: PathBuf,
    /// Compare part meshes where the shapes have them (default: boxes only).
    #[arg(long)]
    meshes: bool,
    /// Points sampled per shape for the shape Chamfer distance.
    #[arg(long, default_value_t = AssemblyOptions::default().shape_points)]
    shape_points: usize,
    /// Points sampled per part for part accuracy.
    #[arg(long, default_value_t = AssemblyOptions::default().part_points)]
    part_points: usize,
    /// Part accuracy threshold on the part Chamfer distance (unit-diagonal units, squared).
    #[arg(long, default_value_t = AssemblyOptions::default().part_threshold)]
    part_threshold: f64,
    /// Contact distance and connectivity threshold (unit-diagonal units).
    #[arg(long, default_value_t = AssemblyOptions::default().contact_threshold)]
    contact_threshold: f64,
    /// Output folder for eval.csv (every pair), eval.json and eval.png; created.
    #[arg(short, long)]
    out: Option<PathBuf>,
    /// Replace an earlier eval output folder.
    #[arg(long)]
    force: bool,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let metrics = AssemblyOptions {
        shape_points: args.shape_points,
        part_points: args.part_points,
        part_threshold: args.part_threshold,
        contact_threshold: args.contact_threshold,
    };
    metrics.validate().map_err(|e| {
        anyhow::anyhow!(e
            .to_string()
            .replace("assembly metrics shape points", "--shape-points")
            .replace("assembly metrics part points", "--part-points")
            .replace("assembly metrics part threshold", "--part-threshold")
            .replace("assembly metrics contact threshold", "--contact-threshold"))
    })?;
    let staged = match &args.out {
        Some(out) => Some(StagedDir::begin(
            out,
            "eval",
            args.force,
            ReplaceRule::default(),
            &[&args.pred, &args.truth],
        )?),
        None => None,
    };
    let opts = EvalOptions {
        metrics,
        use_meshes: args.meshes,
    };
    let report = evaluate(&args.pred, &args.truth, &opts)?;
    let s = &report.summary;
    println!(
        "{} pairs: merge error {:.4}, SCD {:.5}, box Chamfer {:.5}, part accuracy {:.3}, connectivity accuracy {:.3}",
        s.pairs, s.merge_error, s.scd, s.box_chamfer, s.part_accuracy, s.connectivity_accuracy
    );
    if !s.unpaired_predictions.is_empty() {
        eprintln!(
            "warning: {} predictions had no truth (first: {})",
            s.unpaired_predictions.len(),
            s.unpaired_predictions[0]
        );
    }
    if let Some(staged) = staged {
        let dir = staged.path();
        scores::error::write_file(dir.join("eval.csv"), to_csv(&report).as_bytes())?;
        scores::error::write_file(
            dir.join("eval.json"),
            serde_json::to_string_pretty(&report)?.as_bytes(),
        )?;
        scores::render::save_png(&chart(&report)?, &dir.join("eval.png"))?;
        let target = staged.commit()?;
        println!("wrote {}", target.display());
    }
    Ok(())
}
