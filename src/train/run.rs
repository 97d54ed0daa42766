//! The training loop: stages, epochs, batches, checkpoints and exact resume.

use indicatif::{ProgressBar, ProgressStyle};
use rand::Rng;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::time::Instant;

use super::adam::Adam;
use super::data::{shuffle, Tree};
use super::losses::{self, BatchLoss, Terms};
use super::noise;
use super::{epoch_rng, plot, Stage, TrainConfig};
use crate::error::{read_text, write_file, Error, Result};
use crate::model::{fit_normalizer, Model, ModelConfig, TreeRef};
use crate::structure::NodeId;

const STATE_FORMAT: &str = "scores-train-state";
const STATE_VERSION: u32 = 1;
pub const CHECKPOINT_DIR: &str = "checkpoint";

/// One line of the training log (one epoch).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LogRow {
    /// Stage the epoch belongs to.
    pub stage: Stage,
    /// Epoch within its stage, counted from 0 (`log.csv` counts from 1).
    pub epoch: usize,
    /// Optimiser steps of the stage at the end of the epoch.
    pub step: u64,
    /// Mean total loss over the epoch's batches.
    pub loss: f64,
    /// Mean box term over the epoch's batches (see [`Terms`]).
    pub boxes: f64,
    /// Mean symmetry term over the epoch's batches.
    pub syms: f64,
    /// Mean node-type term over the epoch's batches.
    pub types: f64,
    /// Mean commitment term over the epoch's batches.
    pub commit: f64,
    /// Mean clean-vs-noisy hinge over the epoch's batches (stage 2; 0 in older logs).
    #[serde(default)]
    pub contrast: f64,
    /// Mean E_VQ of internal nodes over the epoch's batches.
    pub vq: f64,
    /// Codebook entries the epoch's internal nodes were assigned (0 in stage 3 and the corrector
    /// stage).
    pub codes_used: usize,
    /// Perplexity of those assignments (1 when there are none).
    pub perplexity: f64,
    /// Wall time of the epoch, in seconds.
    pub seconds: f64,
    /// Tree nodes trained on per second over the epoch.
    pub nodes_per_second: f64,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct State {
    format: String,
    version: u32,
    train: TrainConfig,
    finished: Vec<Stage>,
    /// The stage in progress and how many of its epochs are done.
    stage: Stage,
    epoch: usize,
    step: u64,
    log: Vec<LogRow>,
}

/// How to run training.
#[derive(Debug, Clone)]
pub struct TrainOptions {
    /// Folder of the run: model, `checkpoint/`, `log.csv` and `loss_<stage>.png`.
    pub out: PathBuf,
    /// Network settings for a fresh run (the normaliser is fitted to the data).
    pub model: ModelConfig,
    /// Training settings; a resume must use those the run was started with.
    pub train: TrainConfig,
    /// Stages to run, in order.
    pub stages: Vec<Stage>,
    /// Continue the run checkpointed in `out`.
    pub resume: bool,
    /// Train a finished model further (or start an unfinished run over) instead of refusing.
    pub force: bool,
    /// Show a progress bar for every epoch.
    pub progress: bool,
    /// Stop after this many epochs (all stages together) of this call: an interruption.
    pub stop_after: Option<usize>,
}

/// What [`train`] returns.
pub struct TrainOutcome {
    /// The model as trained so far (also saved in `out`).
    pub model: Model,
    /// One row per epoch, earlier calls on the same folder included (stage 1 starts it anew).
    pub log: Vec<LogRow>,
    /// Whether every requested stage is finished.
    pub complete: bool,
}

fn ckpt(out: &Path) -> PathBuf {
    out.join(CHECKPOINT_DIR)
}

/// The checkpoint is a folder (model, optimiser moments, state) replaced whole after every
/// epoch: `next` is written, `current` becomes `previous`, `next` becomes `current`. A kill at
/// any point leaves one complete checkpoint, so a resume never repeats or skips an epoch.
const CURRENT: &str = "current";
const PREVIOUS: &str = "previous";
const NEXT: &str = "next";
const STATE_FILE: &str = "state.json";
const ADAM_FILE: &str = "adam.safetensors";

fn save_checkpoint(out: &Path, model: &Model, adam: &Adam, s: &State) -> Result<()> {
    let root = ckpt(out);
    let next = root.join(NEXT);
    if next.exists() {
        std::fs::remove_dir_all(&next).map_err(|e| Error::io(&next, e))?;
    }
    model.save_unfinished(&next)?;
    adam.save(&next.join(ADAM_FILE))?;
    let text = serde_json::to_string_pretty(s).expect("state serialises");
    write_file(next.join(STATE_FILE), text.as_bytes())?;
    let (current, previous) = (root.join(CURRENT), root.join(PREVIOUS));
    if previous.exists() {
        std::fs::remove_dir_all(&previous).map_err(|e| Error::io(&previous, e))?;
    }
    if current.exists() {
        std::fs::rename(&current, &previous).map_err(|e| Error::io(&current, e))?;
    }
    std::fs::rename(&next, &current).map_err(|e| Error::io(&next, e))?;
    if previous.exists() {
        std::fs::remove_dir_all(&previous).map_err(|e| Error::io(&previous, e))?;
    }
    Ok(())
}

/// The complete checkpoint to resume from: `current`, or `previous` when a kill came between
/// the two renames.
fn checkpoint_to_resume(out: &Path) -> Option<PathBuf> {
    [CURRENT, PREVIOUS]
        .iter()
        .map(|d| ckpt(out).join(d))
        .find(|d| d.join(STATE_FILE).exists())
}

fn load_state(dir: &Path) -> Result<State> {
    let path = dir.join(STATE_FILE);
    let text = read_text(&path)?;
    let s: State = serde_path_to_error::deserialize(&mut serde_json::Deserializer::from_str(&text))
        .map_err(|e| Error::parse(&path, e.path().to_string(), e.into_inner().to_string()))?;
    if s.format != STATE_FORMAT || s.version != STATE_VERSION {
        return Err(Error::parse(&path, "format", "not a scores training state"));
    }
    Ok(s)
}

/// Rows of a `log.csv` written by [`write_log`] (for a model trained further without its
/// checkpoint, so its history is kept).
fn read_log_csv(path: &Path) -> Result<Vec<LogRow>> {
    let text = read_text(path)?;
    let mut rows = Vec::new();
    for (i, line) in text.lines().enumerate().skip(1) {
        let bad = |what: &str| Error::parse(path, format!("line {}", i + 1), what.to_string());
        let f: Vec<&str> = line.split(',').collect();
        if f.len() != 14 {
            return Err(bad("expected 14 columns"));
        }
        let stage = Stage::ALL
            .into_iter()
            .find(|s| s.name() == f[0])
            .ok_or_else(|| bad("unknown stage"))?;
        let num = |k: usize| f[k].parse::<f64>().map_err(|_| bad("not a number"));
        let int = |k: usize| f[k].parse::<u64>().map_err(|_| bad("not a whole number"));
        rows.push(LogRow {
            stage,
            epoch: (int(1)? as usize).saturating_sub(1),
            step: int(2)?,
            loss: num(3)?,
            boxes: num(4)?,
            syms: num(5)?,
            types: num(6)?,
            commit: num(7)?,
            contrast: num(8)?,
            vq: num(9)?,
            codes_used: int(10)? as usize,
            perplexity: num(11)?,
            seconds: num(12)?,
            nodes_per_second: num(13)?,
        });
    }
    Ok(rows)
}

fn params_of(model: &Model, stage: Stage) -> Vec<(String, candle_core::Var)> {
    match stage {
        Stage::Vqvae | Stage::Denoise => model.params().vars_with(&["enc.", "dec."]),
        Stage::Synth => model.params().vars_with(&["gen."]),
        Stage::Fix => model.params().vars_with(&["fix."]),
    }
}

/// Runs (or resumes) training on `trees`, writing the model, checkpoint, log and plots to
/// `opts.out` after every epoch.
pub fn train(opts: &TrainOptions, trees: &[Tree]) -> Result<TrainOutcome> {
    if trees.is_empty() {
        return Err(Error::invalid("training data", "has no trees"));
    }
    let out = &opts.out;
    let first = *opts
        .stages
        .first()
        .ok_or_else(|| Error::invalid("train", "no stage"))?;
    let resumable = checkpoint_to_resume(out);
    let has_model = out.join(crate::model::CONFIG_FILE).exists();
    // Folders of older releases have no integrity record: their models count as finished.
    let finished_model = has_model && Model::integrity(out)?.is_none_or(|i| i.finished);
    let (mut model, mut state) = match resumable {
        Some(dir) if opts.resume && !finished_model => {
            let s = load_state(&dir)?;
            if s.train != opts.train {
                return Err(Error::invalid(
                    dir.join(STATE_FILE).display().to_string(),
                    "the run was started with other training settings (seed, epochs, batch...); \
                     resume with the same ones",
                ));
            }
            (Model::load_unfinished(&dir)?, s)
        }
        _ => {
            if finished_model && !opts.force {
                return Err(Error::invalid(
                    out.display().to_string(),
                    "already holds a finished model; pass --force to train it further (or, with \
                     stage vqvae, to replace it), or choose another --out",
                ));
            }
            if has_model && !finished_model && !opts.force {
                return Err(Error::invalid(
                    out.display().to_string(),
                    if opts.resume {
                        "holds an unfinished model but no complete checkpoint to resume; pass \
                         --force to start over"
                    } else {
                        "already holds an unfinished training run; pass --resume to continue it or \
                         --force to start over"
                    },
                ));
            }
            // The history so far, kept when a model is trained further.
            let mut log = match &resumable {
                Some(dir) => load_state(dir).map(|s| s.log).unwrap_or_default(),
                None if out.join("log.csv").exists() => read_log_csv(&out.join("log.csv"))?,
                None => Vec::new(),
            };
            let model = if first == Stage::Vqvae {
                log.clear();
                let mut cfg = opts.model.clone();
                cfg.normalizer = fit_normalizer(trees);
                Model::new(cfg, opts.train.seed)?
            } else {
                if !has_model {
                    return Err(Error::invalid(
                        out.display().to_string(),
                        format!(
                            "has no model to run stage {} on; run the earlier stages first",
                            first.name()
                        ),
                    ));
                }
                Model::load_unfinished(out)?
            };
            if ckpt(out).exists() {
                std::fs::remove_dir_all(ckpt(out)).map_err(|e| Error::io(ckpt(out), e))?;
            }
            let finished = Stage::ALL.iter().copied().filter(|s| *s < first).collect();
            (
                model,
                State {
                    format: STATE_FORMAT.into(),
                    version: STATE_VERSION,
                    train: opts.train.clone(),
                    finished,
                    stage: first,
                    epoch: 0,
                    step: 0,
                    log,
                },
            )
        }
    };
    if opts.stages.contains(&Stage::Fix) && !state.finished.contains(&Stage::Fix) {
        model = model.with_corrector(opts.train.seed)?;
    }
    let mut epochs_run = 0usize;
    for &stage in &opts.stages {
        if state.finished.contains(&stage) {
            continue;
        }
        let total = opts.train.epochs[stage.index()];
        let start = if state.stage == stage { state.epoch } else { 0 };
        let mut adam = Adam::new(params_of(&model, stage), opts.train.lr[stage.index()])?;
        if state.stage == stage && start > 0 {
            let dir = checkpoint_to_resume(out)
                .ok_or_else(|| Error::invalid(out.display().to_string(), "the checkpoint is missing"))?;
            adam.load(&dir.join(ADAM_FILE), state.step)?;
        }
        state.stage = stage;
        for epoch in start..total {
            if opts.stop_after.is_some_and(|n| epochs_run >= n) {
                return Ok(TrainOutcome {
                    model,
                    log: state.log,
                    complete: false,
                });
            }
            let row = run_epoch(&mut model, &mut adam, stage, epoch, trees, opts)?;
            tracing::info!(
                "{} epoch {}/{}: loss {:.4} box {:.4} vq {:.4} codes {} ({:.0} nodes/s)",
                stage.name(),
                epoch + 1,
                total,
                row.loss,
                row.boxes,
                row.vq,
                row.codes_used,
                row.nodes_per_second
            );
            state.log.push(row);
            state.epoch = epoch + 1;
            state.step = adam.step;
            save_checkpoint(out, &model, &adam, &state)?;
            model.save_unfinished(out)?;
            write_log(out, &state.log)?;
            epochs_run += 1;
        }
        state.finished.push(stage);
        state.epoch = 0;
        state.step = 0;
        save_checkpoint(out, &model, &adam, &state)?;
    }
    model.save(out)?;
    write_log(out, &state.log)?;
    Ok(TrainOutcome {
        model,
        log: state.log,
        complete: true,
    })
}

fn write_log(out: &Path, log: &[LogRow]) -> Result<()> {
    let mut csv = String::from(
        "stage,epoch,step,loss,boxes,syms,types,commit,contrast,vq,codes_used,perplexity,seconds,nodes_per_second\n",
    );
    for r in log {
        csv.push_str(&format!(
            "{},{},{},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{},{:.3},{:.2},{:.0}\n",
            r.stage.name(),
            r.epoch + 1,
            r.step,
            r.loss,
            r.boxes,
            r.syms,
            r.types,
            r.commit,
            r.contrast,
            r.vq,
            r.codes_used,
            r.perplexity,
            r.seconds,
            r.nodes_per_second
        ));
    }
    write_file(out.join("log.csv"), csv.as_bytes())?;
    for stage in Stage::ALL {
        let rows: Vec<&LogRow> = log.iter().filter(|r| r.stage == stage).collect();
        if rows.len() >= 2 {
            plot::loss_curves(&out.join(format!("loss_{}.png", stage.name())), &rows)?;
        }
    }
    Ok(())
}

/// A training item: the input tree, the target tree and stage-specific extras.
struct Item {
    input: Tree,
    target: Tree,
    /// Stage 2: clean item (commitment applies). Stage 3: the node to re-synthesise.
    clean: bool,
    node: NodeId,
}

fn items_for(stage: Stage, trees: &[Tree], cfg: &TrainConfig, rng: &mut impl Rng) -> Vec<Item> {
    let mut order: Vec<usize> = (0..trees.len()).collect();
    shuffle(&mut order, rng);
    let mut items = Vec::new();
    match stage {
        Stage::Vqvae => {
            for &i in &order {
                let t = &trees[i];
                items.push(Item {
                    input: t.clone(),
                    target: t.clone(),
                    clean: true,
                    node: 0,
                });
                for _ in 0..cfg.subtrees_per_shape {
                    if let Some(n) = t.random_internal(2, rng) {
                        if n != t.hierarchy.root {
                            let s = t.subtree(n);
                            items.push(Item {
                                input: s.clone(),
                                target: s,
                                clean: true,
                                node: 0,
                            });
                        }
                    }
                }
            }
            // Mix whole shapes and substructures within batches.
            shuffle(&mut items, rng);
        }
        Stage::Denoise => {
            // (clean, noisy) pairs of the same substructure, kept together in batches.
            for &i in &order {
                let t = &trees[i];
                let scale = noise::scale_of(&t.boxes);
                for _ in 0..cfg.samples_per_shape {
                    let Some(n) = t.random_internal(2, rng) else {
                        continue;
                    };
                    if cfg.noise.detach > 0.0 && rng.random_bool(cfg.noise.detach.min(1.0)) {
                        if let Some(input) = noise::detached(t, rng) {
                            items.push(Item {
                                input: t.clone(),
                                target: t.clone(),
                                clean: true,
                                node: 0,
                            });
                            items.push(Item {
                                input,
                                target: t.clone(),
                                clean: false,
                                node: 0,
                            });
                            continue;
                        }
                    }
                    if cfg.noise.merge > 0.0 && rng.random_bool(cfg.noise.merge.min(1.0)) {
                        if let Some((clean, input)) = noise::merged(t, &cfg.noise, scale, rng) {
                            items.push(Item {
                                input: clean.clone(),
                                target: clean.clone(),
                                clean: true,
                                node: 0,
                            });
                            items.push(Item {
                                input,
                                target: clean,
                                clean: false,
                                node: 0,
                            });
                            continue;
                        }
                    }
                    let s = if rng.random_bool(cfg.whole_share.clamp(0.0, 1.0)) {
                        t.clone()
                    } else {
                        t.subtree(n)
                    };
                    let level = rng.random_range(cfg.noise.min_scale..=1.0);
                    let input = noise::noisy(&s, &cfg.noise, level, scale, rng);
                    items.push(Item {
                        input: s.clone(),
                        target: s.clone(),
                        clean: true,
                        node: 0,
                    });
                    items.push(Item {
                        input,
                        target: s,
                        clean: false,
                        node: 0,
                    });
                }
            }
        }
        Stage::Fix => {
            for &i in &order {
                let t = &trees[i];
                let scale = noise::scale_of(&t.boxes);
                for _ in 0..cfg.samples_per_shape {
                    let r: f64 = rng.random();
                    let pair = if r < cfg.fix_clean_share {
                        let s = if rng.random_bool(cfg.whole_share.clamp(0.0, 1.0)) {
                            t.clone()
                        } else {
                            t.random_internal(2, rng)
                                .map_or_else(|| t.clone(), |n| t.subtree(n))
                        };
                        Some((s.clone(), s))
                    } else if r < cfg.fix_clean_share + cfg.fix_cross_share {
                        let u = &trees[rng.random_range(0..trees.len())];
                        noise::crossed(t, u, &cfg.noise, rng)
                    } else if rng.random_bool(0.5) {
                        noise::merged(t, &cfg.noise, scale, rng)
                    } else {
                        let s = if rng.random_bool(cfg.whole_share.clamp(0.0, 1.0)) {
                            t.clone()
                        } else {
                            t.random_internal(2, rng)
                                .map_or_else(|| t.clone(), |n| t.subtree(n))
                        };
                        let level = rng.random_range(cfg.noise.min_scale..=1.0);
                        let input = noise::noisy(&s, &cfg.noise, level, scale, rng);
                        Some((s, input))
                    };
                    if let Some((target, input)) = pair {
                        items.push(Item {
                            input,
                            target,
                            clean: false,
                            node: 0,
                        });
                    }
                }
            }
        }
        Stage::Synth => {
            for &i in &order {
                let t = &trees[i];
                let counts = t.leaf_counts();
                let cands: Vec<NodeId> = t
                    .internal_nodes()
                    .into_iter()
                    .filter(|&n| (2..=cfg.synth_max_leaves).contains(&counts[n]))
                    .collect();
                if cands.is_empty() {
                    continue;
                }
                for _ in 0..cfg.samples_per_shape {
                    let n = cands[rng.random_range(0..cands.len())];
                    let missing = rng.random_bool(0.5);
                    let corrupted = if missing {
                        noise::remove_part(t, n, rng).or_else(|| noise::duplicate_part(t, n, rng))
                    } else {
                        noise::duplicate_part(t, n, rng).or_else(|| noise::remove_part(t, n, rng))
                    };
                    let Some((input, node)) = corrupted else { continue };
                    items.push(Item {
                        input,
                        target: t.subtree(n),
                        clean: false,
                        node,
                    });
                }
            }
        }
    }
    items
}

fn run_epoch(
    model: &mut Model,
    adam: &mut Adam,
    stage: Stage,
    epoch: usize,
    trees: &[Tree],
    opts: &TrainOptions,
) -> Result<LogRow> {
    let cfg = &opts.train;
    let mut rng = epoch_rng(cfg.seed, stage, epoch);
    let start = Instant::now();
    let items = items_for(stage, trees, cfg, &mut rng);
    if stage == Stage::Vqvae && !model.codebook().initialised()? {
        let sample: Vec<Tree> = items
            .iter()
            .take(4 * cfg.batch)
            .map(|i| i.input.clone())
            .collect();
        losses::init_codebook(model, &sample, &mut rng)?;
    }
    // Even batches keep stage 2's pairs together.
    let batches: Vec<&[Item]> = items.chunks(cfg.batch.max(2) / 2 * 2).collect();
    let bar = if opts.progress {
        let b = ProgressBar::new(batches.len() as u64);
        b.set_style(
            ProgressStyle::with_template("{prefix} [{bar:30}] {pos}/{len} {msg} ({eta})")
                .expect("template")
                .progress_chars("=> "),
        );
        b.set_prefix(format!(
            "{} {}/{}",
            stage.name(),
            epoch + 1,
            cfg.epochs[stage.index()]
        ));
        b
    } else {
        ProgressBar::hidden()
    };
    let mut sum = Terms::default();
    let mut assigned: Vec<u32> = Vec::new();
    for batch in &batches {
        let inputs: Vec<TreeRef> = batch.iter().map(|i| i.input.as_ref()).collect();
        let targets: Vec<TreeRef> = batch.iter().map(|i| i.target.as_ref()).collect();
        let bl: BatchLoss = match stage {
            Stage::Vqvae | Stage::Denoise => {
                let commit: Vec<bool> = batch.iter().map(|i| i.clean).collect();
                losses::reconstruction(model, &inputs, &targets, &commit, stage == Stage::Denoise, cfg)?
            }
            Stage::Synth => {
                let nodes: Vec<NodeId> = batch.iter().map(|i| i.node).collect();
                losses::synthesis(model, &inputs, &nodes, &targets, cfg)?
            }
            Stage::Fix => losses::correction(model, &inputs, &targets, cfg)?,
        };
        let grads = bl
            .loss
            .backward()
            .map_err(|e| Error::invalid("backprop", e.to_string()))?;
        adam.step(&grads)?;
        if let Some(a) = &bl.assignments {
            if stage == Stage::Vqvae {
                losses::update_codebook(model, a, &mut rng)?;
            }
            let idx: Vec<u32> =
                a.1.to_vec1()
                    .map_err(|e| Error::invalid("codebook", e.to_string()))?;
            assigned.extend(idx);
        }
        if !bl.terms.total.is_finite() {
            return Err(Error::invalid(
                format!("{} epoch {}", stage.name(), epoch + 1),
                "the loss is not finite (try a lower learning rate)",
            ));
        }
        sum.add(&bl.terms);
        bar.set_message(format!("loss {:.4}", bl.terms.total));
        bar.inc(1);
    }
    bar.finish_and_clear();
    let n = batches.len().max(1) as f64;
    let mean = sum.scaled(1.0 / n);
    let usage = model.codebook().usage(&assigned);
    let secs = start.elapsed().as_secs_f64();
    Ok(LogRow {
        stage,
        epoch,
        step: adam.step,
        loss: mean.total,
        boxes: mean.boxes,
        syms: mean.syms,
        types: mean.types,
        commit: mean.commit,
        contrast: mean.contrast,
        vq: mean.vq,
        codes_used: usage.used,
        perplexity: usage.perplexity,
        seconds: secs,
        nodes_per_second: sum.nodes as f64 / secs.max(1e-9),
    })
}

/// Throughput of the batched networks on `trees`: forward passes and training steps.
#[derive(Debug, Clone, Copy)]
pub struct BenchReport {
    /// Tree nodes per second through a forward pass with hard snapping (planning included).
    pub forward_nodes_per_second: f64,
    /// Tree nodes per second through a stage-1 training step (loss, backprop, Adam update).
    pub train_nodes_per_second: f64,
    /// Nodes of the measured batch.
    pub batch_nodes: usize,
}

/// Times `reps` forward passes and `reps` stage-1 training steps on the first `batch` trees.
/// The steps change the weights of `model` (and of its clones, which share them): measure a
/// throwaway model.
pub fn bench(model: &Model, trees: &[Tree], batch: usize, reps: usize) -> Result<BenchReport> {
    let b: Vec<TreeRef> = trees.iter().take(batch).map(Tree::as_ref).collect();
    let plan = model.plan(&b)?;
    let nodes = plan.num_nodes();
    let t = Instant::now();
    for _ in 0..reps {
        let plan = model.plan(&b)?;
        model.forward(&plan, crate::model::Snap::Hard, true, true)?;
    }
    let fwd = (nodes * reps) as f64 / t.elapsed().as_secs_f64();
    let cfg = TrainConfig::default();
    let mut adam = Adam::new(params_of(model, Stage::Vqvae), 1e-4)?;
    let commit = vec![true; b.len()];
    let t = Instant::now();
    for _ in 0..reps {
        let bl = losses::reconstruction(model, &b, &b, &commit, false, &cfg)?;
        let g = bl
            .loss
            .backward()
            .map_err(|e| Error::invalid("backprop", e.to_string()))?;
        adam.step(&g)?;
    }
    let tr = (nodes * reps) as f64 / t.elapsed().as_secs_f64();
    Ok(BenchReport {
        forward_nodes_per_second: fwd,
        train_nodes_per_second: tr,
        batch_nodes: nodes,
    })
}
