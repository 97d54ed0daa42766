use crate::cli::ModelArg;
use anyhow::{bail, Context};
use scores::bench::speed::{profile, standard_cases, summarize, CaseTiming, GroupSummary};
use scores::model::Model;
use serde::Serialize;
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct Args {
    #[command(flatten)]
    model: ModelArg,
    /// GRASS chairs: a prepared dataset folder (index.json) or the raw GRASS folder; the shared
    /// data's GRASS folder when omitted, synthetic shapes when none is readable.
    #[arg(long)]
    data: Option<PathBuf>,
    /// Number of merges of 5 to 8 parts.
    #[arg(long, default_value_t = 20)]
    merges: usize,
    /// Iterations of the 30-part composition.
    #[arg(long, default_value_t = 20)]
    iterations: usize,
    /// Iterations of each merge (the authors' demo: 16).
    #[arg(long, default_value_t = 16)]
    merge_iterations: usize,
    /// Threads for the networks' matrix products (the targets are for one core).
    #[arg(long, default_value_t = 1)]
    threads: usize,
    /// Write every timing to this JSON file.
    #[arg(long)]
    json: Option<PathBuf>,
    /// Replace an existing JSON file.
    #[arg(long)]
    force: bool,
}

#[derive(Serialize)]
struct Report<'a> {
    source: &'a str,
    threads: usize,
    groups: &'a [GroupSummary],
    cases: &'a [CaseTiming],
}

pub fn run(args: Args) -> anyhow::Result<()> {
    if args.threads == 0 {
        bail!("--threads must be at least 1");
    }
    if let Some(p) = &args.json {
        if p.exists() && !args.force {
            bail!("{} exists; pass --force to replace it", p.display());
        }
    }
    // candle's matrix products and rayon read the thread count from here.
    std::env::set_var("RAYON_NUM_THREADS", args.threads.to_string());
    let model = Model::open(&args.model.dir)?;
    let data = args
        .data
        .clone()
        .unwrap_or_else(|| scores::shared_data_dir().join("grass-chairs"));
    let (cases, source) = standard_cases(Some(&data), args.merges, args.iterations, args.merge_iterations)?;
    let timings = profile(&model, &cases);
    let groups = summarize(&timings);
    println!("cases from {source}, {} thread(s)", args.threads);
    println!(
        "{:<10} {:>5} {:>6} {:>9} {:>9} {:>9} | {:>8} {:>8} {:>8} {:>8} {:>8} {:>8}",
        "group",
        "cases",
        "failed",
        "median s",
        "min s",
        "max s",
        "scoring",
        "adjust",
        "rescore",
        "synth",
        "other",
        "vq*"
    );
    for g in &groups {
        let s = &g.shares;
        let pc = |v: f64| format!("{:.1}%", 100.0 * v);
        println!(
            "{:<10} {:>5} {:>6} {:>9.4} {:>9.4} {:>9.4} | {:>8} {:>8} {:>8} {:>8} {:>8} {:>8}",
            g.group,
            g.cases,
            g.failed,
            g.median_seconds,
            g.min_seconds,
            g.max_seconds,
            pc(s.scoring),
            pc(s.adjustment),
            pc(s.rescoring),
            pc(s.synthesis),
            pc(s.other),
            pc(s.vq_search)
        );
    }
    println!("(* nearest-codebook search, part of scoring, adjustment and synthesis)");
    for t in timings.iter().filter(|t| t.error.is_some()) {
        println!("failed: {}: {}", t.name, t.error.as_deref().unwrap_or(""));
    }
    if let Some(p) = &args.json {
        let r = Report {
            source: &source,
            threads: args.threads,
            groups: &groups,
            cases: &timings,
        };
        std::fs::write(p, serde_json::to_string_pretty(&r)?)
            .with_context(|| format!("writing {}", p.display()))?;
        println!("wrote {}", p.display());
    }
    Ok(())
}
