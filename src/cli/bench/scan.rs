//! `scores bench scan`: scan completion on synthetic scans of test shapes, with the lowest box
//! (a leg on chairs) left unscanned, and complete scans as the control.

use anyhow::Context;
use rand::SeedableRng;
use rayon::prelude::*;
use scores::apps::scan::{completion_trial, ScanTrial};
use scores::error::write_file;
use scores::io::{DatasetIndex, Split};
use scores::model::Model;
use scores::render::{grid, render_items, save_png, RenderItem, RenderOptions, View};
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct Args {
    /// Dataset folder (index.json) whose test shapes are scanned.
    #[arg(long)]
    data: PathBuf,
    #[command(flatten)]
    common: crate::cli::complete::CompletionArgs,
    #[arg(long, default_value_t = 100)]
    shapes: usize,
    /// Points per unit area of box surface.
    #[arg(long, default_value_t = 400.0)]
    density: f64,
    /// Point noise, relative to the shape diagonal.
    #[arg(long, default_value_t = 0.005)]
    noise: f64,
    /// Output folder: scan.csv, scan.json, scan.png.
    #[arg(short, long)]
    out: PathBuf,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    anyhow::ensure!(
        args.density > 0.0 && args.density.is_finite(),
        "--density must be positive"
    );
    anyhow::ensure!(
        args.noise >= 0.0 && args.noise.is_finite(),
        "--noise must be >= 0"
    );
    let opts = args.common.options()?;
    if args.out.join("scan.json").exists() && !args.common.force {
        anyhow::bail!(
            "{} holds earlier results; pass --force to replace them",
            args.out.display()
        );
    }
    let model = Model::open(&args.common.model.dir)
        .with_context(|| format!("loading the model {}", args.common.model.dir.display()))?;
    let index = DatasetIndex::load(&args.data).with_context(|| format!("loading {}", args.data.display()))?;
    let mut shapes = index.load_shapes(&args.data, Some(Split::Test))?;
    shapes.retain(|s| s.parts.len() >= 3);
    shapes.truncate(args.shapes);
    let start = std::time::Instant::now();
    let results: Vec<_> = shapes
        .par_iter()
        .enumerate()
        .flat_map_iter(|(i, s)| {
            [true, false].into_iter().map({
                let (model, opts) = (&model, &opts);
                move |drop| {
                    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(
                        args.common.seed ^ (i as u64 * 2 + drop as u64),
                    );
                    completion_trial(model, s, drop, args.density, args.noise, opts, &mut rng)
                        .map(|r| (s, r))
                        .map_err(|e| format!("{}: {e}", s.id))
                }
            })
        })
        .collect();
    let mut trials: Vec<ScanTrial> = Vec::new();
    let mut pictures = Vec::new();
    for r in results {
        match r {
            Ok((truth, (t, fitted, output))) => {
                if t.case == "missing-lowest" && pictures.len() < 6 {
                    pictures.push((truth.clone(), fitted, output));
                }
                trials.push(t);
            }
            Err(e) => eprintln!("failed: {e}"),
        }
    }
    std::fs::create_dir_all(&args.out)?;
    let mut csv = String::from(
        "shape,case,truth_boxes,fitted_boxes,output_boxes,restored,distance_fitted,distance_output\n",
    );
    for t in &trials {
        csv.push_str(&format!(
            "{},{},{},{},{},{},{:.5},{:.5}\n",
            t.shape,
            t.case,
            t.truth_boxes,
            t.fitted_boxes,
            t.output_boxes,
            t.restored,
            t.distance_fitted,
            t.distance_output
        ));
    }
    write_file(args.out.join("scan.csv"), csv.as_bytes())?;
    let mut summary = serde_json::Map::new();
    println!("| case | trials | box count right | distance fitted -> output |");
    println!("|---|---|---|---|");
    for case in ["missing-lowest", "complete"] {
        let ts: Vec<&ScanTrial> = trials.iter().filter(|t| t.case == case).collect();
        if ts.is_empty() {
            continue;
        }
        let n = ts.len() as f64;
        let right = ts.iter().filter(|t| t.restored).count() as f64 / n;
        let df = ts.iter().map(|t| t.distance_fitted).sum::<f64>() / n;
        let dout = ts.iter().map(|t| t.distance_output).sum::<f64>() / n;
        println!(
            "| {case} | {} | {:.1}% | {df:.4} -> {dout:.4} |",
            ts.len(),
            100.0 * right
        );
        summary.insert(
            case.into(),
            serde_json::json!({"trials": ts.len(), "count_right": right, "distance_fitted": df, "distance_output": dout}),
        );
    }
    summary.insert("seconds".into(), serde_json::json!(start.elapsed().as_secs_f64()));
    write_file(
        args.out.join("scan.json"),
        serde_json::to_string_pretty(&serde_json::json!({"summary": summary, "trials": trials}))?.as_bytes(),
    )?;
    if !pictures.is_empty() {
        let ropts = RenderOptions::gallery(vec![View::ThreeQuarter]);
        let mut tiles = Vec::new();
        for (truth, fitted, output) in &pictures {
            for (s, cap) in [(truth, "truth"), (fitted, "scan boxes"), (output, "completed")] {
                let mut item = RenderItem::new(s, None);
                item.caption = Some(format!("{} {cap}", truth.id));
                tiles.push(render_items(&[item], &ropts)?);
            }
        }
        let img = grid(&tiles, 3).expect("pictures");
        save_png(&img, &args.out.join("scan.png"))?;
    }
    println!(
        "{} trials in {:.1} s; results in {}",
        trials.len(),
        start.elapsed().as_secs_f64(),
        args.out.display()
    );
    Ok(())
}
