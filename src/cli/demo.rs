//! `scores demo`: the main job on the bundled data, end to end, in a few seconds.

use crate::cli::ModelArg;
use scores::compose::optimize::ComposeOptions;
use scores::io::{self, DatasetIndex, ImportOptions, Split};
use scores::jobs::compose::SourceSpec;
use scores::jobs::compose::{run as compose_job, ComposeJob};
use scores::structure::Shape;
use std::path::{Path, PathBuf};

#[derive(clap::Args)]
pub struct Args {
    /// Output folder (datasets are imported into it, one folder per composition).
    #[arg(short, long, default_value = "out/demo")]
    out: PathBuf,
    #[command(flatten)]
    model: ModelArg,
    /// Shared data folder (default: $SCORES_DATA or ../shared/data).
    #[arg(long)]
    data: Option<PathBuf>,
}

/// Imports a dataset unless it is already there.
fn ensure_dataset(kind: &str, input: &Path, out: &Path) -> anyhow::Result<DatasetIndex> {
    if let Ok(idx) = DatasetIndex::load(out) {
        return Ok(idx);
    }
    let opts = ImportOptions::default();
    let report = match kind {
        "grass" => io::grass::import(input, out, &opts)?,
        _ => io::psb::import(input, out, &opts)?,
    };
    println!(
        "imported {} {kind} shapes into {}",
        report.index.shapes.len(),
        out.display()
    );
    Ok(report.index)
}

/// Parts above the shape's median box height, and parts below it.
fn upper_and_lower(shape: &Shape) -> (Vec<usize>, Vec<usize>) {
    let mut ys: Vec<f64> = shape.parts.iter().map(|p| p.obb.center.y).collect();
    ys.sort_by(f64::total_cmp);
    let mid = ys[ys.len() / 2];
    (0..shape.parts.len()).partition(|&i| shape.parts[i].obb.center.y >= mid)
}

fn compose_pair(
    args: &Args,
    name: &str,
    a: &Path,
    b: &Path,
    scale_to: Option<f64>,
    auto_orient: bool,
) -> anyhow::Result<()> {
    let (sa, sb) = (io::load_shape(a)?, io::load_shape(b)?);
    let (upper, _) = upper_and_lower(&sa);
    let (_, lower) = upper_and_lower(&sb);
    let job = ComposeJob {
        model_dir: args.model.dir.clone(),
        sources: vec![
            SourceSpec {
                path: a.to_path_buf(),
                parts: Some(upper),
            },
            SourceSpec {
                path: b.to_path_buf(),
                parts: Some(lower),
            },
        ],
        offsets: vec![],
        options: ComposeOptions::default(),
        out_dir: args.out.join(name),
        overwrite: true,
        any_category: false,
        scale_to,
        parts_db: None,
        docking: true,
        rotations: vec![],
        auto_orient,
        pictures: true,
        extra_files: vec![],
    };
    let (_, r) = compose_job(&job).map_err(crate::cli::job_error)?;
    println!(
        "{name}: upper parts of {} + lower parts of {}: {} -> {} parts, {} iterations, energy {:.3} -> {:.3}, {:.2} s",
        sa.id, sb.id, r.input_parts, r.output_parts, r.iterations, r.initial_energy, r.final_energy, r.seconds
    );
    if auto_orient {
        println!(
            "  sources turned about the up axis by {:?} degrees",
            r.orientation_degrees
        );
    }
    for c in &r.changes {
        println!("  {c}");
    }
    println!("  {}", job.out_dir.join("before_after.png").display());
    Ok(())
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let data = args.data.clone().unwrap_or_else(scores::shared_data_dir);
    let grass_dir = args.out.join("data/grass");
    let grass = ensure_dataset("grass", &data.join("grass-chairs"), &grass_dir)?;
    let tests: Vec<_> = grass
        .entries(Some(Split::Test))
        .filter(|e| e.parts >= 6)
        .take(2)
        .collect();
    anyhow::ensure!(
        tests.len() == 2,
        "the GRASS test split has fewer than two chairs with 6 parts"
    );
    compose_pair(
        &args,
        "grass-merge",
        &grass_dir.join(&tests[0].file),
        &grass_dir.join(&tests[1].file),
        None,
        false,
    )?;

    let psb_dir = args.out.join("data/psb");
    let psb = ensure_dataset("psb", &data.join("psb"), &psb_dir)?;
    let chairs: Vec<_> = psb
        .shapes
        .iter()
        .filter(|e| e.category.as_deref() == Some("chair"))
        .take(2)
        .collect();
    anyhow::ensure!(chairs.len() == 2, "the PSB data has fewer than two chairs");
    // PSB chairs are about 2 units across, GRASS chairs (the model's training data) about 1.5,
    // and they face every which way: the model turns each to where it finds it most plausible.
    compose_pair(
        &args,
        "psb-merge",
        &psb_dir.join(&chairs[0].file),
        &psb_dir.join(&chairs[1].file),
        Some(1.5),
        true,
    )?;
    Ok(())
}
