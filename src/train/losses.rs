//! One optimisation step of each stage: the losses over a batch.

use candle_core::Tensor;
use rand::Rng;

use super::data::Tree;
use super::TrainConfig;
use crate::error::Result;
use crate::model::fold::{rows, synth_forward};
use crate::model::params::ce;
use crate::model::{Codebook, Model, Plan, Snap, TreeRef, BOX_SIZE, SYM_SIZE};
use crate::structure::NodeId;

/// Loss terms of one batch (plain numbers for the log).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Terms {
    /// Weighted sum of the terms: the loss that is minimised.
    pub total: f64,
    /// Mean squared error of the box parameters (unweighted, as are the terms below).
    pub boxes: f64,
    /// Mean squared error of the symmetry parameters (0 when the model predicts none).
    pub syms: f64,
    /// Cross-entropy of the node types (0 in the corrector stage).
    pub types: f64,
    /// Commitment error of the clean trees' codes to their codebook entries (stages 1 and 2).
    pub commit: f64,
    /// Clean-vs-noisy hinge (stage 2).
    pub contrast: f64,
    /// Mean E_VQ over the batch's internal nodes.
    pub vq: f64,
    /// Tree nodes in the batch (summed by [`Terms::add`], kept by [`Terms::scaled`]).
    pub nodes: usize,
}

impl Terms {
    /// Adds `o` term by term, to sum over batches.
    pub fn add(&mut self, o: &Terms) {
        self.total += o.total;
        self.boxes += o.boxes;
        self.syms += o.syms;
        self.types += o.types;
        self.commit += o.commit;
        self.contrast += o.contrast;
        self.vq += o.vq;
        self.nodes += o.nodes;
    }

    /// Every term times `s`, except `nodes` (e.g. `1 / batches` for the mean of a sum).
    pub fn scaled(&self, s: f64) -> Terms {
        Terms {
            total: self.total * s,
            boxes: self.boxes * s,
            syms: self.syms * s,
            types: self.types * s,
            commit: self.commit * s,
            contrast: self.contrast * s,
            vq: self.vq * s,
            nodes: self.nodes,
        }
    }
}

fn scalar(t: &Tensor) -> Result<f64> {
    t.to_dtype(candle_core::DType::F64)
        .and_then(|t| t.to_scalar::<f64>())
        .map_err(ce("loss"))
}

fn mse(a: &Tensor, b: &Tensor) -> Result<Tensor> {
    (a - b)
        .and_then(|d| d.sqr())
        .and_then(|d| d.mean_all())
        .map_err(ce("mse"))
}

fn types_target(plan: &Plan, dev: &candle_core::Device) -> Result<Tensor> {
    Tensor::from_slice(&plan.types_down, plan.types_down.len(), dev).map_err(ce("types"))
}

/// The built losses of a batch (tensors, for backprop) with their values.
pub struct BatchLoss {
    /// The scalar loss, to backpropagate.
    pub loss: Tensor,
    /// Its terms as plain numbers.
    pub terms: Terms,
    /// Raw internal outer codes and their assignments (for the codebook's moving averages).
    pub assignments: Option<(Tensor, Tensor)>,
}

/// Stage 1 and 2: reconstruct `targets` (same structure) from `inputs`, snapping internal
/// outer codes straight-through. The commitment term covers the trees flagged in `commit`.
pub fn reconstruction(
    model: &Model,
    inputs: &[TreeRef],
    targets: &[TreeRef],
    commit: &[bool],
    pairs: bool,
    cfg: &TrainConfig,
) -> Result<BatchLoss> {
    let plan = model.plan(inputs)?;
    let norm = &model.config.normalizer;
    let (tb, ts) = plan.targets(targets, norm)?;
    let dev = model.device();
    let f = model.forward(&plan, Snap::StraightThrough, true, true)?;
    let fe = ce("reconstruction loss");
    let boxes_t = rows(&tb, BOX_SIZE, dev, &model.proto)?;
    let l_box = mse(f.boxes.as_ref().expect("heads"), &boxes_t)?;
    let mut loss = (&l_box * cfg.w_box).map_err(&fe)?;
    let mut terms = Terms {
        boxes: scalar(&l_box)?,
        nodes: plan.num_nodes(),
        ..Terms::default()
    };
    if let Some(s) = &f.syms {
        let l = mse(s, &rows(&ts, SYM_SIZE, dev, &model.proto)?)?;
        terms.syms = scalar(&l)?;
        loss = (loss + (l * cfg.w_sym).map_err(&fe)?).map_err(&fe)?;
    }
    let logits = f.logits.as_ref().expect("heads");
    let l_cls = candle_nn::loss::cross_entropy(logits, &types_target(&plan, dev)?).map_err(&fe)?;
    terms.types = scalar(&l_cls)?;
    loss = (loss + (l_cls * cfg.w_type).map_err(&fe)?).map_err(&fe)?;
    let mut assignments = None;
    if let (Some(z), Some((idx, q))) = (&f.internal, &f.snapped) {
        let err = Codebook::errors(z, q)?;
        terms.vq = scalar(&err.mean_all().map_err(&fe)?)?;
        let rows_c: Vec<u32> = plan
            .internal_keys
            .iter()
            .enumerate()
            .filter(|(_, (t, _))| commit[*t])
            .map(|(i, _)| i as u32)
            .collect();
        let beta = model.config.commitment as f64;
        if !rows_c.is_empty() && !model.config.ablations.no_vq && beta > 0.0 {
            let sel = Tensor::from_slice(&rows_c, rows_c.len(), dev).map_err(&fe)?;
            let zc = z.index_select(&sel, 0).map_err(&fe)?;
            let qc = q.index_select(&sel, 0).map_err(&fe)?;
            let l = mse(&zc, &qc)?;
            terms.commit = scalar(&l)?;
            loss = (loss + (l * beta).map_err(&fe)?).map_err(&fe)?;
        }
        assignments = Some((z.detach(), idx.clone()));
    }
    // The hinge shapes the substructure prior: the No-VQ ablation and the global baseline
    // have none, so they are trained as plain denoising autoencoders.
    let prior = !model.config.ablations.no_vq;
    if pairs && prior && cfg.contrastive > 0.0 && plan.num_trees >= 2 {
        // Trees come as (clean, noisy) pairs of one substructure: the noisy E_VQ must exceed
        // `ratio` times the clean one's (and the margin), at the root and on average over
        // the internal nodes.
        let n = plan.num_trees / 2 * 2;
        let z = f.outer.narrow(0, 0, n).map_err(&fe)?;
        let (_, q) = model.codebook().nearest(&z)?;
        let root = Codebook::errors(&z, &q)?;
        let mut hinge = pair_hinge(&root, n, cfg)?;
        if cfg.contrastive_nodes {
            if let (Some(z), Some((_, q))) = (&f.internal, &f.snapped) {
                let e = Codebook::errors(z, q)?;
                let m = plan.internal_keys.len();
                let mut avg = vec![0f32; n * m];
                let mut cnt = vec![0f32; n];
                for (j, &(t, _)) in plan.internal_keys.iter().enumerate() {
                    if t < n {
                        cnt[t] += 1.0;
                        avg[t * m + j] = 1.0;
                    }
                }
                for t in 0..n {
                    for j in 0..m {
                        avg[t * m + j] /= cnt[t].max(1.0);
                    }
                }
                let a = rows(&avg, m, dev, &model.proto)?;
                let mean = a
                    .matmul(&e.unsqueeze(1).map_err(&fe)?)
                    .and_then(|x| x.squeeze(1))
                    .map_err(&fe)?;
                hinge = (hinge + pair_hinge(&mean, n, cfg)?).map_err(&fe)?;
            }
        }
        terms.contrast = scalar(&hinge)?;
        loss = (loss + (hinge * cfg.contrastive).map_err(&fe)?).map_err(&fe)?;
    }
    terms.total = scalar(&loss)?;
    Ok(BatchLoss {
        loss,
        terms,
        assignments,
    })
}

/// relu(ratio * e_clean - e_noisy) (+ relu(margin - e_noisy)) over (clean, noisy) pairs.
fn pair_hinge(e: &Tensor, n: usize, cfg: &TrainConfig) -> Result<Tensor> {
    let fe = ce("contrastive loss");
    let e = e.reshape((n / 2, 2)).map_err(&fe)?;
    let ec = e.narrow(1, 0, 1).map_err(&fe)?;
    let en = e.narrow(1, 1, 1).map_err(&fe)?;
    let mut hinge = ((ec * cfg.contrastive_ratio).map_err(&fe)? - &en)
        .and_then(|d| d.relu())
        .and_then(|d| d.mean_all())
        .map_err(&fe)?;
    if cfg.contrastive_margin > 0.0 {
        let m = (en.neg().map_err(&fe)? + cfg.contrastive_margin)
            .and_then(|d| d.relu())
            .and_then(|d| d.mean_all())
            .map_err(&fe)?;
        hinge = (hinge + m).map_err(&fe)?;
    }
    Ok(hinge)
}

/// Stage 3: synthesise the clean substructures `targets` from the codes of nodes `nodes`
/// of the corrupted trees `inputs` (encoder and decoder frozen).
pub fn synthesis(
    model: &Model,
    inputs: &[TreeRef],
    nodes: &[NodeId],
    targets: &[TreeRef],
    cfg: &TrainConfig,
) -> Result<BatchLoss> {
    let in_plan = model.plan(inputs)?;
    let codes = model.synthesis_code_tensor(&in_plan, nodes)?.detach();
    let plan = model.plan(targets)?;
    let dev = model.device();
    let fe = ce("synthesis loss");
    let sf = synth_forward(&model.nets.gen, &plan, &codes)?;
    let boxes_t = rows(&plan.leaf_boxes, BOX_SIZE, dev, &model.proto)?;
    let l_box = mse(&sf.boxes, &boxes_t)?;
    let mut terms = Terms {
        boxes: scalar(&l_box)?,
        nodes: plan.num_nodes(),
        ..Terms::default()
    };
    let mut loss = (&l_box * cfg.w_box).map_err(&fe)?;
    if let Some(s) = &sf.syms {
        let l = mse(s, &rows(&plan.sym_params, SYM_SIZE, dev, &model.proto)?)?;
        terms.syms = scalar(&l)?;
        loss = (loss + (l * cfg.w_sym).map_err(&fe)?).map_err(&fe)?;
    }
    let l_cls = candle_nn::loss::cross_entropy(&sf.logits, &types_target(&plan, dev)?).map_err(&fe)?;
    terms.types = scalar(&l_cls)?;
    // Structure is what synthesis is for: the type loss weighs more than in reconstruction.
    loss = (loss + (l_cls * (4.0 * cfg.w_type)).map_err(&fe)?).map_err(&fe)?;
    terms.total = scalar(&loss)?;
    Ok(BatchLoss {
        loss,
        terms,
        assignments: None,
    })
}

/// The corrector stage: the corrected boxes and symmetry parameters of `inputs` against those
/// of `targets` (same structure), parents snapped as in composition. Only the corrector
/// learns (its inputs are detached).
pub fn correction(
    model: &Model,
    inputs: &[TreeRef],
    targets: &[TreeRef],
    cfg: &TrainConfig,
) -> Result<BatchLoss> {
    let plan = model.plan(inputs)?;
    let norm = &model.config.normalizer;
    let (tb, ts) = plan.targets(targets, norm)?;
    let dev = model.device();
    let fe = ce("correction loss");
    let f = model.forward(&plan, Snap::Hard, true, false)?;
    let fixed = f
        .fixed_boxes
        .as_ref()
        .ok_or_else(|| crate::error::Error::invalid("corrector stage", "the model has no corrector"))?;
    let l_box = mse(fixed, &rows(&tb, BOX_SIZE, dev, &model.proto)?)?;
    let mut terms = Terms {
        boxes: scalar(&l_box)?,
        nodes: plan.num_nodes(),
        ..Terms::default()
    };
    let mut loss = (&l_box * cfg.w_box).map_err(&fe)?;
    if let Some(s) = &f.fixed_syms {
        let l = mse(s, &rows(&ts, SYM_SIZE, dev, &model.proto)?)?;
        terms.syms = scalar(&l)?;
        loss = (loss + (l * cfg.w_sym).map_err(&fe)?).map_err(&fe)?;
    }
    terms.total = scalar(&loss)?;
    Ok(BatchLoss {
        loss,
        terms,
        assignments: None,
    })
}

/// Moves the codebook toward the batch's assignments (stage 1 only).
pub fn update_codebook(model: &Model, a: &(Tensor, Tensor), rng: &mut impl Rng) -> Result<()> {
    let c = &model.config;
    model.codebook().ema_update(&a.0, &a.1, c.ema_decay, 0.05, rng)
}

/// Makes the codebook start from real codes: one unsnapped pass over `trees`.
pub fn init_codebook(model: &Model, trees: &[Tree], rng: &mut impl Rng) -> Result<()> {
    let refs: Vec<TreeRef> = trees.iter().map(Tree::as_ref).collect();
    let plan = model.plan(&refs)?;
    let f = model.forward(&plan, Snap::Off, false, true)?;
    if let Some(z) = &f.internal {
        model.codebook().init_from(z, rng)?;
    }
    Ok(())
}
