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
    /// Only evaluate the model in --out on the test split.
    Eval,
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
    #[arg(long, default_value_t = 40)]
    epochs_vqvae: usize,
    #[arg(long, default_value_t = 40)]
    epochs_denoise: usize,
    #[arg(long, default_value_t = 20)]
    epochs_synth: usize,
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
    /// Ablation: no snapping, no commitment loss.
    #[arg(long)]
    no_vq: bool,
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
}

pub fn run(args: Args) -> anyhow::Result<()> {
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
        },
        // The model remembers its category so composition can refuse foreign sources.
        category: single_category(&index),
        ..ModelConfig::default()
    };
    let train_cfg = TrainConfig {
        seed: args.seed,
        epochs: [args.epochs_vqvae, args.epochs_denoise, args.epochs_synth],
        batch: args.batch,
        contrastive: args.contrastive,
        contrastive_ratio: args.contrastive_ratio,
        contrastive_margin: args.contrastive_margin,
        contrastive_nodes: !args.contrastive_root_only,
        samples_per_shape: args.samples_per_shape,
        ..TrainConfig::default()
    };
    if args.bench {
        let mut trees = load(Split::Train)?;
        trees.truncate(args.limit.unwrap_or(usize::MAX));
        let mut cfg = model_cfg;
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
    if args.stage != StageArg::Eval {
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
            StageArg::Eval => unreachable!(),
        };
        let opts = TrainOptions {
            out: out.clone(),
            model: model_cfg,
            train: train_cfg.clone(),
            stages,
            resume: args.resume,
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
    let model = Model::load(&out).with_context(|| format!("loading the model in {}", out.display()))?;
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
    println!(
        "denoising: box error {:.5} noisy -> {:.5} adjusted",
        r.denoise_error_before, r.denoise_error_after
    );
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
