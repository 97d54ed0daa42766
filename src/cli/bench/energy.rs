//! `scores bench energy`: does the composition energy see contact? Real test shapes against
//! themselves with their lower parts lowered; `--fit` fits the detachment weight on the
//! training shapes first.

use crate::cli::ModelArg;
use anyhow::Context;
use scores::bench::cross::CutRule;
use scores::bench::energy::{
    chart, check, fit_contact_weight, fit_detachment_weight, summarize, EnergyCheckOptions,
};
use scores::compose::energy::EnergyWeights;
use scores::error::write_file;
use scores::io::{DatasetIndex, Split};
use scores::model::Model;
use scores::render::save_png;
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct Args {
    /// Dataset folder (with index.json).
    #[arg(long)]
    data: PathBuf,
    #[command(flatten)]
    model: ModelArg,
    /// Test shapes to check (the first ones of the split).
    #[arg(long, default_value_t = 200)]
    shapes: usize,
    /// How far the lower parts are lowered, shares of the diagonal (comma separated).
    #[arg(long, default_value = "0.05,0.1", value_delimiter = ',')]
    drops: Vec<f64>,
    /// Also fit the detachment weight on this many training shapes (0: no fit) and check with it.
    #[arg(long, default_value_t = 0)]
    fit: usize,
    /// The share of detaching corruptions the fitted weight must score worse.
    #[arg(long, default_value_t = 0.99)]
    coverage: f64,
    /// With --fit, the share of training shapes lowered by the first of --drops that the fitted
    /// contact weight must score worse (0.99, as for detachment, gives the shipped weight).
    #[arg(long, default_value_t = 0.99)]
    contact_coverage: f64,
    /// Only the shapes of this category (datasets that mix several, e.g. ShapeAssembly's
    /// chair, table and storage).
    #[arg(long)]
    category: Option<String>,
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Output folder: energy.csv, energy.json, energy.png.
    #[arg(short, long)]
    out: PathBuf,
    /// Replace the results of an earlier run.
    #[arg(long)]
    force: bool,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    anyhow::ensure!(args.shapes > 0, "--shapes must be at least 1");
    anyhow::ensure!(
        args.drops.iter().all(|d| d.is_finite() && *d > 0.0),
        "--drops must be positive numbers, got {:?}",
        args.drops
    );
    for (name, v) in [
        ("--coverage", args.coverage),
        ("--contact-coverage", args.contact_coverage),
    ] {
        anyhow::ensure!((0.0..=1.0).contains(&v), "{name} must be in 0..=1, got {v}");
    }
    if args.out.join("energy.json").exists() && !args.force {
        anyhow::bail!(
            "{} holds results of an earlier run; choose another folder or pass --force",
            args.out.display()
        );
    }
    let model = Model::open(&args.model.dir)
        .with_context(|| format!("loading the model {}", args.model.dir.display()))?;
    let mut index =
        DatasetIndex::load(&args.data).with_context(|| format!("loading {}", args.data.display()))?;
    if let Some(cat) = &args.category {
        index = scores::train::data::select_category(&index, cat)
            .map_err(|e| anyhow::anyhow!("--category {cat} in {}: {e}", args.data.display()))?;
    }
    let mut weights = EnergyWeights::default();
    let mut contact_fit = None;
    let fit = if args.fit > 0 {
        let mut train = index.load_shapes(&args.data, Some(Split::Train))?;
        train.truncate(args.fit);
        let fit = fit_detachment_weight(&model, &train, args.coverage, weights.tolerance, args.seed)?;
        println!(
            "fit on {} detaching corruptions of {} training shapes: weight {:.2} scores {:.0}% of them worse (the prior alone {:.1}%)",
            fit.corruptions,
            train.len(),
            fit.weight,
            100.0 * fit.coverage,
            100.0 * fit.prior_worse
        );
        weights.detachment = fit.weight;
        let with = EnergyCheckOptions {
            weights,
            seed: args.seed,
            ..Default::default()
        };
        let c = fit_contact_weight(&model, &train, args.drops[0], args.contact_coverage, &with)?;
        println!(
            "fit on {} training shapes lowered by {}: contact weight {:.3} scores {:.0}% of them worse (without the contact term {:.1}%)",
            c.shapes,
            args.drops[0],
            c.weight,
            100.0 * c.coverage,
            100.0 * c.worse_without
        );
        weights.contact = c.weight;
        contact_fit = Some(c);
        Some(fit)
    } else {
        None
    };
    let mut shapes = index.load_shapes(&args.data, Some(Split::Test))?;
    shapes.truncate(args.shapes);
    let opts = EnergyCheckOptions {
        drops: args.drops.clone(),
        cut: CutRule::Seat,
        weights,
        seed: args.seed,
        ..Default::default()
    };
    let start = std::time::Instant::now();
    let results = check(&model, &shapes, &opts)?;
    let summary = summarize(&results, &opts.drops);
    std::fs::create_dir_all(&args.out).with_context(|| format!("creating {}", args.out.display()))?;
    let mut csv = String::from("shape,prior,total,interpenetration,contacts");
    for d in &opts.drops {
        csv.push_str(&format!(
            ",prior_lowered_{d},total_lowered_{d},detachment_lowered_{d},interpenetration_lowered_{d},contacts_lowered_{d}"
        ));
    }
    csv.push('\n');
    for r in &results {
        csv.push_str(&format!(
            "{},{:.6},{:.6},{:.6},{}",
            r.shape, r.original.prior, r.original.total, r.original.interpenetration, r.original.contacts
        ));
        for e in &r.lowered {
            csv.push_str(&format!(
                ",{:.6},{:.6},{:.6},{:.6},{}",
                e.prior, e.total, e.detachment, e.interpenetration, e.contacts
            ));
        }
        csv.push('\n');
    }
    write_file(args.out.join("energy.csv"), csv.as_bytes())?;
    let json = serde_json::json!({
        "weights": opts.weights,
        "fit": fit,
        "contact_fit": contact_fit,
        "summary": summary,
        "seconds": start.elapsed().as_secs_f64(),
    });
    write_file(
        args.out.join("energy.json"),
        serde_json::to_string_pretty(&json)?.as_bytes(),
    )?;
    save_png(&chart(&summary)?, &args.out.join("energy.png"))?;
    println!(
        "{} test shapes, detachment weight {:.1}, support weight {:.1}, contact weight {:.2} ({:.1} s)",
        results.len(),
        opts.weights.detachment,
        opts.weights.support,
        opts.weights.contact,
        start.elapsed().as_secs_f64()
    );
    for s in &summary {
        println!(
            "lowered by {:.2} of the diagonal: worse in {:.1}% (prior alone {:.1}%); energy {:+.1}% (prior alone {:+.1}%)",
            s.drop,
            100.0 * s.worse_total,
            100.0 * s.worse_prior,
            100.0 * s.mean_change_total,
            100.0 * s.mean_change_prior
        );
        println!(
            "  still attached and overlapping less lowered (lower parts running up through the upper ones): {:.1}%; the rest worse in {:.1}%",
            100.0 * s.attached_less_overlap,
            100.0 * s.worse_total_of_the_rest
        );
    }
    println!("results in {}", args.out.display());
    Ok(())
}
