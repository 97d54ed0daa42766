//! `scores evolve`: set evolution by crossover, generation by generation, resumable.

use crate::cli::ModelArg;
use anyhow::Context;
use indicatif::{ProgressBar, ProgressStyle};
use scores::apps::evolve::{attempts_csv, gallery, Attempt, EvolveOptions, Population};
use scores::compose::optimize::ComposeOptions;
use scores::error::write_file;
use scores::io::{save_shape, DatasetIndex};
use scores::model::Model;
use scores::render::save_png;
use std::io::IsTerminal;
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct Args {
    /// Dataset folder (index.json) the founders come from.
    #[arg(long)]
    data: PathBuf,
    #[command(flatten)]
    model: ModelArg,
    /// Founders: this many shapes of the split, drawn by the seed.
    #[arg(long, default_value_t = 8)]
    founders: usize,
    /// Split the founders come from: test, train or all.
    #[arg(long, default_value = "test")]
    split: String,
    /// Generations to reach (with --resume, counted from the start).
    #[arg(long, default_value_t = 3)]
    generations: usize,
    /// Crossovers per generation (each gives two children).
    #[arg(long, default_value_t = 12)]
    offspring: usize,
    /// Re-synthesis threshold of the compositions.
    #[arg(long, default_value_t = 0.7)]
    eta: f64,
    /// Iterations of each composition.
    #[arg(long, default_value_t = 10)]
    iterations: usize,
    /// Quantile of the founders' mean node error a child may not exceed (0.5: at least as
    /// plausible as the median founder).
    #[arg(long, default_value_t = 0.5)]
    quantile: f64,
    /// Least distance of a child to every member (relative to the diagonal).
    #[arg(long, default_value_t = 0.03)]
    novelty: f64,
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Output folder: population.json, attempts.csv/json, children/, gen_<g>.png.
    #[arg(short, long)]
    out: PathBuf,
    /// Continue the population in the output folder.
    #[arg(long)]
    resume: bool,
    /// Start over in an output folder that holds a population.
    #[arg(long)]
    force: bool,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    anyhow::ensure!(
        args.eta.is_finite() && args.eta >= 0.0,
        "--eta must be a number >= 0"
    );
    anyhow::ensure!(args.offspring > 0, "--offspring must be at least 1");
    anyhow::ensure!(
        !(args.resume && args.force),
        "--resume and --force exclude each other"
    );
    let model = Model::open(&args.model.dir)
        .with_context(|| format!("loading the model {}", args.model.dir.display()))?;
    let opts = EvolveOptions {
        offspring: args.offspring,
        seed: args.seed,
        compose: ComposeOptions {
            eta_threshold: args.eta,
            iterations: args.iterations,
            seed: args.seed,
            ..Default::default()
        },
        plausibility_quantile: args.quantile,
        novelty: args.novelty,
        ..Default::default()
    };
    let pop_file = args.out.join("population.json");
    let attempts_file = args.out.join("attempts.json");
    let (mut population, mut attempts): (Population, Vec<Attempt>) = if pop_file.exists() {
        if args.resume {
            let p: Population = serde_json::from_str(
                &std::fs::read_to_string(&pop_file)
                    .with_context(|| format!("reading {}", pop_file.display()))?,
            )
            .with_context(|| format!("{} is not a population file", pop_file.display()))?;
            let a: Vec<Attempt> = match std::fs::read_to_string(&attempts_file) {
                Ok(t) => serde_json::from_str(&t)
                    .with_context(|| format!("{} is not an attempts file", attempts_file.display()))?,
                Err(_) => vec![],
            };
            println!(
                "resuming {}: {} members after {} generations ({} earlier attempts)",
                args.out.display(),
                p.members.len(),
                p.generations,
                a.len()
            );
            (p, a)
        } else if args.force {
            (found(&args, &model, &opts)?, vec![])
        } else {
            anyhow::bail!(
                "{} holds a population; pass --resume to continue it or --force to start over",
                args.out.display()
            );
        }
    } else {
        (found(&args, &model, &opts)?, vec![])
    };
    let todo = args.generations.saturating_sub(population.generations);
    let bar = if std::io::stderr().is_terminal() {
        ProgressBar::new(todo as u64)
    } else {
        ProgressBar::hidden()
    };
    bar.set_style(
        ProgressStyle::with_template("{bar:40} {pos}/{len} generations {msg}").expect("valid template"),
    );
    std::fs::create_dir_all(args.out.join("children"))
        .with_context(|| format!("creating {}", args.out.display()))?;
    for _ in 0..todo {
        let new = population.evolve(&model, &opts)?;
        let g = population.generations;
        let accepted: Vec<&Attempt> = new.iter().filter(|a| a.accepted).collect();
        for a in &accepted {
            let m = population
                .members
                .iter()
                .find(|m| m.shape.id == a.child)
                .expect("accepted children are members");
            save_shape(
                &m.shape,
                args.out.join("children").join(format!("{}.json", a.child)),
            )?;
        }
        if !accepted.is_empty() {
            save_png(
                &gallery(&population, &accepted)?,
                &args.out.join(format!("gen_{g}.png")),
            )?;
        }
        println!(
            "generation {g}: {} of {} children kept, population {}",
            accepted.len(),
            new.len(),
            population.members.len()
        );
        attempts.extend(new);
        // Written after every generation, so an interrupted run resumes from the last one.
        write_file(&pop_file, serde_json::to_string(&population)?.as_bytes())?;
        write_file(
            &attempts_file,
            serde_json::to_string_pretty(&attempts)?.as_bytes(),
        )?;
        write_file(args.out.join("attempts.csv"), attempts_csv(&attempts).as_bytes())?;
        bar.inc(1);
    }
    bar.finish_and_clear();
    let kept = attempts.iter().filter(|a| a.accepted).count();
    println!(
        "{} generations, {kept} of {} children kept (bar: mean node error {:.3}); results in {}",
        population.generations,
        attempts.len(),
        population.bar,
        args.out.display()
    );
    Ok(())
}

fn found(args: &Args, model: &Model, opts: &EvolveOptions) -> anyhow::Result<Population> {
    let index = DatasetIndex::load(&args.data)
        .with_context(|| format!("loading the dataset {}", args.data.display()))?;
    let split = super::split_arg(&args.split)?;
    let mut shapes = index.load_shapes(&args.data, split)?;
    if let Some(cat) = &model.config.category {
        shapes.retain(|s| s.category.as_deref().is_none_or(|c| c == cat));
    }
    shapes.retain(|s| s.parts.len() >= 3 && s.hierarchy.is_some());
    anyhow::ensure!(
        shapes.len() >= 2,
        "{} has fewer than two usable shapes",
        args.data.display()
    );
    // A seeded draw of founders.
    use rand::seq::SliceRandom;
    use rand::SeedableRng;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(args.seed);
    shapes.shuffle(&mut rng);
    shapes.truncate(args.founders.max(2));
    Ok(Population::found(model, shapes, opts)?)
}
