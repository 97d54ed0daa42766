use anyhow::{bail, Context};
use clap::ValueEnum;
use std::io::IsTerminal;
use std::path::PathBuf;

use scores::io::dataset::{DatasetIndex, Split};
use scores::model::{Ablations, Model, ModelConfig};
use scores::train::{self, data, Stage, TrainConfig, TrainOptions};

#[derive(Clone, Copy, Debug, ValueEnum, PartialEq, Eq)]
enum StageArg {
    /// VQ-VAE, then denoising, then synthesis, then evaluation on the test split.
    All,
    Vqvae,
    Denoise,
    Synth,
    /// The corrector (added to a trained model; everything else stays as it is).
    Fix,
    /// Only evaluate the model in --out on the test split.
    Eval,
    /// Only measure how far adjustment moves clean training shapes (the noise floor below
    /// which composition leaves a shape alone) and record it in the model's config.json.
    Calibrate,
}

/// Baseline models trained by the same command.
#[derive(Clone, Copy, Debug, ValueEnum, PartialEq, Eq)]
enum BaselineArg {
    /// GRASS-style global denoising autoencoder: decoding from the root code alone (no inner
    /// codes, no codebook snapping, no prior hinge), trained on whole shapes only (stage 1
    /// without standalone substructures, stage 2 with whole noisy shapes), no synthesis stage.
    Global,
}

#[derive(clap::Args)]
pub struct Args {
    /// Dataset folder written by `scores import`.
    #[arg(long)]
    data: PathBuf,
    /// Model folder: written by training, read by --stage eval.
    #[arg(long, short, required_unless_present = "bench")]
    out: Option<PathBuf>,
    #[arg(long, value_enum, default_value = "all")]
    stage: StageArg,
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Continue the run checkpointed in --out.
    #[arg(long)]
    resume: bool,
    /// Train the finished model in --out further (a later stage, or again), keeping its log;
    /// with --stage vqvae or all, replace it. Also starts an unfinished run over.
    #[arg(long)]
    force: bool,
    #[arg(long, default_value_t = 40)]
    epochs_vqvae: usize,
    #[arg(long, default_value_t = 40)]
    epochs_denoise: usize,
    #[arg(long, default_value_t = 20)]
    epochs_synth: usize,
    #[arg(long, default_value_t = 30)]
    epochs_fix: usize,
    /// Trees per optimisation step.
    #[arg(long, default_value_t = 64)]
    batch: usize,
    /// Length of inner and outer codes.
    #[arg(long, default_value_t = 64)]
    feature: usize,
    /// Width of hidden layers.
    #[arg(long, default_value_t = 128)]
    hidden: usize,
    /// Codebook entries.
    #[arg(long, default_value_t = 128)]
    codebook: usize,
    /// Commitment weight of the VQ loss.
    #[arg(long, default_value_t = 0.25)]
    commitment: f32,
    /// Weight of the denoising stage's clean-vs-noisy VQ error hinge (0 = off).
    #[arg(long, default_value_t = 1.0)]
    contrastive: f64,
    /// Stage 2: the noisy root's E_VQ must exceed this many times the clean one's.
    #[arg(long, default_value_t = 2.0)]
    contrastive_ratio: f64,
    /// Stage 2: and exceed this value (0 = off).
    #[arg(long, default_value_t = 1.0)]
    contrastive_margin: f64,
    /// Stage 2: hinge on the root E_VQ only (not on the mean over internal nodes).
    #[arg(long)]
    contrastive_root_only: bool,
    /// Stage 2: fraction of noisy samples made like a composition's input (two part groups of
    /// a whole shape, induced hierarchies joined, one group moved away, all boxes noised).
    #[arg(long, default_value_t = 0.5)]
    merge_fraction: f64,
    /// Stage 2: largest distance a merged sample's second group moves (fraction of the scale).
    #[arg(long, default_value_t = 0.4)]
    merge_distance: f64,
    /// Stage 2: largest box noise level of merged samples.
    #[arg(long, default_value_t = 0.1)]
    merge_noise: f64,
    /// Stage 2: fraction of noisy samples that are the shape with its lower parts lowered or
    /// pushed in, or its upper parts slid aside (negatives that teach the prior contact).
    #[arg(long, default_value_t = 0.0)]
    detach_fraction: f64,
    /// Stage 2 and 3: samples drawn per shape and epoch.
    #[arg(long, default_value_t = 2)]
    samples_per_shape: usize,
    /// Ablation: outer codes without the sibling's inner code.
    #[arg(long)]
    no_sibling_inner: bool,
    /// Ablation: outer codes from the parent's inner and outer codes.
    #[arg(long)]
    concat_parent_inner: bool,
    /// Ablation: leaf boxes from outer codes only.
    #[arg(long)]
    no_leaf_inner: bool,
    /// Ablation: no substructure prior (no snapping, no commitment loss, no stage-2 hinge).
    #[arg(long)]
    no_vq: bool,
    /// Train a baseline instead of SCORES (overrides the ablation switches and sets
    /// --epochs-synth to 0 for `global`).
    #[arg(long, value_enum)]
    baseline: Option<BaselineArg>,
    /// Train and evaluate on the shapes of this category only (datasets that mix several,
    /// e.g. ShapeAssembly's chair, table and storage); the model records it.
    #[arg(long)]
    category: Option<String>,
    /// Use only the first N training shapes (quick runs).
    #[arg(long)]
    limit: Option<usize>,
    /// Substructures per test shape in the prior evaluation.
    #[arg(long, default_value_t = 4)]
    eval_per_shape: usize,
    /// Measure the networks' throughput (nodes/second) instead of training.
    #[arg(long)]
    bench: bool,
    /// Calibration: the share of clean training shapes whose adjustment moves no more than
    /// the recorded noise floor.
    #[arg(long, default_value_t = 0.99)]
    floor_quantile: f64,
}

/// Checks the options before anything is read or written.
fn validate(args: &Args) -> anyhow::Result<()> {
    let fraction = |name: &str, v: f64| {
        anyhow::ensure!(
            v.is_finite() && (0.0..=1.0).contains(&v),
            "{name} must be between 0 and 1, got {v}"
        );
        Ok(())
    };
    let non_negative = |name: &str, v: f64| {
        anyhow::ensure!(
            v.is_finite() && v >= 0.0,
            "{name} must be a finite number >= 0, got {v}"
        );
        Ok(())
    };
    let epochs = [
        ("--epochs-vqvae", args.epochs_vqvae, StageArg::Vqvae),
        ("--epochs-denoise", args.epochs_denoise, StageArg::Denoise),
        ("--epochs-synth", args.epochs_synth, StageArg::Synth),
    ];
    match args.stage {
        StageArg::All if epochs.iter().all(|e| e.1 == 0) && args.epochs_fix == 0 => {
            anyhow::bail!("every --epochs-* option is 0: there is nothing to train")
        }
        stage => {
            for (name, n, s) in epochs {
                anyhow::ensure!(!(stage == s && n == 0), "{name} is 0: there is nothing to train");
            }
        }
    }
    fraction("--merge-fraction", args.merge_fraction)?;
    fraction("--detach-fraction", args.detach_fraction)?;
    non_negative("--merge-distance", args.merge_distance)?;
    non_negative("--merge-noise", args.merge_noise)?;
    non_negative("--contrastive", args.contrastive)?;
    non_negative("--contrastive-ratio", args.contrastive_ratio)?;
    non_negative("--contrastive-margin", args.contrastive_margin)?;
    non_negative("--commitment", args.commitment as f64)?;
    for (name, v) in [
        ("--batch", args.batch),
        ("--feature", args.feature),
        ("--hidden", args.hidden),
        ("--codebook", args.codebook),
        ("--samples-per-shape", args.samples_per_shape),
    ] {
        anyhow::ensure!(v > 0, "{name} must be at least 1");
    }
    Ok(())
}

pub fn run(args: Args) -> anyhow::Result<()> {
    validate(&args)?;
    let mut index = DatasetIndex::load(&args.data)?;
    if let Some(cat) = &args.category {
        index = data::select_category(&index, cat)
            .with_context(|| format!("--category {cat} in {}", args.data.display()))?;
    }
    let load = |split| -> anyhow::Result<Vec<data::Tree>> {
        let shapes = index.load_shapes(&args.data, Some(split))?;
        let (trees, skipped) = data::trees_of(&shapes)?;
        if !skipped.is_empty() {
            eprintln!("{} shapes without a hierarchy skipped", skipped.len());
        }
        Ok(trees)
    };
    let model_cfg = ModelConfig {
        feature: args.feature,
        hidden: args.hidden,
        codebook: args.codebook,
        commitment: args.commitment,
        ablations: Ablations {
            no_sibling_inner: args.no_sibling_inner,
            concat_parent_inner: args.concat_parent_inner,
            no_leaf_inner: args.no_leaf_inner,
            no_vq: args.no_vq,
            global: false,
        },
        // The model remembers its category so composition can refuse foreign sources.
        category: single_category(&index),
        ..ModelConfig::default()
    };
    let mut model_cfg = model_cfg;
    let mut train_cfg = TrainConfig {
        seed: args.seed,
        epochs: [
            args.epochs_vqvae,
            args.epochs_denoise,
            args.epochs_synth,
            args.epochs_fix,
        ],
        batch: args.batch,
        contrastive: args.contrastive,
        contrastive_ratio: args.contrastive_ratio,
        contrastive_margin: args.contrastive_margin,
        contrastive_nodes: !args.contrastive_root_only,
        samples_per_shape: args.samples_per_shape,
        noise: scores::train::noise::NoiseConfig {
            merge: args.merge_fraction,
            merge_distance: args.merge_distance,
            merge_noise: args.merge_noise,
            detach: args.detach_fraction,
            ..Default::default()
        },
        ..TrainConfig::default()
    };
    if args.baseline == Some(BaselineArg::Global) {
        if args.no_sibling_inner || args.concat_parent_inner || args.no_leaf_inner || args.no_vq {
            bail!("--baseline global sets its own switches; drop the ablation flags");
        }
        model_cfg.ablations = Ablations::global_dae();
        train_cfg.subtrees_per_shape = 0;
        train_cfg.whole_share = 1.0;
        train_cfg.epochs[Stage::Synth.index()] = 0;
    }
    if args.bench {
        let mut trees = load(Split::Train)?;
        trees.truncate(args.limit.unwrap_or(usize::MAX));
        let mut cfg = model_cfg.clone();
        cfg.normalizer = train::fit_normalizer(&trees);
        let model = Model::new(cfg, args.seed)?;
        println!("model: {} parameters", model.num_params());
        for batch in [16, 64, 256] {
            let r = train::bench(&model.clone(), &trees, batch, 5)?;
            println!(
                "batch {batch:>4} trees ({:>5} nodes): forward {:>9.0} nodes/s, training step {:>8.0} nodes/s",
                r.batch_nodes, r.forward_nodes_per_second, r.train_nodes_per_second
            );
        }
        return Ok(());
    }
    let out = args.out.clone().expect("clap requires --out");
    if args.stage != StageArg::Eval && args.stage != StageArg::Calibrate {
        let mut trees = load(Split::Train)?;
        trees.truncate(args.limit.unwrap_or(usize::MAX));
        if trees.is_empty() {
            bail!("{}: no training shapes with hierarchies", args.data.display());
        }
        let stages = match args.stage {
            StageArg::All => Stage::ALL.to_vec(),
            StageArg::Vqvae => vec![Stage::Vqvae],
            StageArg::Denoise => vec![Stage::Denoise],
            StageArg::Synth => vec![Stage::Synth],
            StageArg::Fix => vec![Stage::Fix],
            StageArg::Eval | StageArg::Calibrate => unreachable!(),
        };
        let opts = TrainOptions {
            out: out.clone(),
            model: model_cfg,
            train: train_cfg.clone(),
            stages,
            resume: args.resume,
            force: args.force,
            progress: std::io::stderr().is_terminal(),
            stop_after: None,
        };
        let t = std::time::Instant::now();
        eprintln!("training on {} shapes into {}", trees.len(), out.display());
        let outcome = train::train(&opts, &trees)?;
        eprintln!(
            "trained in {:.1} min ({} epochs logged)",
            t.elapsed().as_secs_f64() / 60.0,
            outcome.log.len()
        );
        if args.stage != StageArg::All {
            return Ok(());
        }
    }
    let mut model = Model::load(&out).with_context(|| format!("loading the model in {}", out.display()))?;
    if matches!(args.stage, StageArg::All | StageArg::Calibrate) {
        let mut trees = load(Split::Train)?;
        trees.truncate(args.limit.unwrap_or(usize::MAX).min(1000));
        anyhow::ensure!(
            (0.0..=1.0).contains(&args.floor_quantile),
            "--floor-quantile must be in 0..=1, got {}",
            args.floor_quantile
        );
        let floor = train::adjustment_floor(&model, &trees, args.floor_quantile)?;
        model.config.adjust_floor = Some(floor);
        model.save(&out)?;
        println!(
            "adjustment noise floor: {floor:.4} of the diagonal ({:.0}th percentile over {} training shapes); recorded in {}",
            100.0 * args.floor_quantile,
            trees.len(),
            out.join("config.json").display()
        );
        if args.stage == StageArg::Calibrate {
            return Ok(());
        }
    }
    let tests = load(Split::Test)?;
    if tests.is_empty() {
        bail!("{}: no test shapes with hierarchies", args.data.display());
    }
    let r = train::evaluate(&model, &tests, &train_cfg.noise, args.eval_per_shape, args.seed)?;
    println!("test shapes: {}", r.shapes);
    println!(
        "box reconstruction error (mean squared L2 of 12 numbers): {:.5} snapped, {:.5} raw; mean center error {:.4}",
        r.box_error_snapped, r.box_error_raw, r.center_error_snapped
    );
    println!(
        "codebook: {} of {} entries used, perplexity {:.1}",
        r.codes_used, r.codebook_size, r.perplexity
    );
    println!(
        "prior: {} clean vs {} noisy substructures, ROC AUC {:.4} (root E_VQ), {:.4} (mean E_VQ); mean root E_VQ {:.4} clean, {:.4} noisy",
        r.substructures, r.substructures, r.auc_root, r.auc_mean, r.mean_vq_clean, r.mean_vq_noisy
    );
    if let (Some(a), Some(c), Some(n)) = (r.auc_residual, r.mean_residual_clean, r.mean_residual_noisy) {
        println!(
            "prior by reconstruction residual: ROC AUC {a:.4}; mean residual {c:.5} clean, {n:.5} noisy"
        );
    }
    println!(
        "denoising: box error {:.5} noisy -> {:.5} adjusted",
        r.denoise_error_before, r.denoise_error_after
    );
    if let (Some(b), Some(a)) = (r.denoise_whole_before, r.denoise_whole_after) {
        println!("denoising whole shapes: box error {b:.5} noisy -> {a:.5} adjusted");
    }
    println!(
        "synthesis: {:.1}% of {} corrupted substructures re-synthesised with the right part count",
        100.0 * r.synth_count_accuracy,
        r.synth_cases
    );
    let text = serde_json::to_string_pretty(&r)?;
    std::fs::write(out.join("eval.json"), text)
        .with_context(|| format!("writing {}", out.join("eval.json").display()))?;
    Ok(())
}

/// The category shared by every shape of a dataset, if there is one.
fn single_category(index: &DatasetIndex) -> Option<String> {
    let first = index.shapes.first()?.category.clone()?;
    index
        .shapes
        .iter()
        .all(|e| e.category.as_deref() == Some(first.as_str()))
        .then_some(first)
}
