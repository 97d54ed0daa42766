//! The batched evaluator: runs a [`Plan`] level by level, each network once per level over
//! every tree of the forest (dynamic batching, as GRASS's torchfold does).

use candle_core::{Device, Tensor};

use super::codebook::Codebook;
use super::config::{ModelConfig, BOX_SIZE, SYM_SIZE};
use super::nets::{Nets, Synth};
use super::nn::cat_cols;
use super::params::ce;
use super::plan::Plan;
use crate::error::Result;

/// What happens to the outer code of an internal node before it is decoded further.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Snap {
    /// Decode the raw code.
    Off,
    /// Forward the nearest entry, backward to the raw code (straight-through estimator).
    StraightThrough,
    /// Replace by the nearest entry (inference).
    Hard,
}

/// Everything a forward pass over a forest computes.
pub struct Forward {
    /// Inner codes, [num_up, F] (rows as in the plan).
    pub inner: Tensor,
    /// Raw outer codes, [num_down, F].
    pub outer: Tensor,
    /// Raw outer codes of the internal nodes (plan's `internal_down` order), [n_int, F].
    pub internal: Option<Tensor>,
    /// Nearest codebook entries of `internal` and their indices.
    pub snapped: Option<(Tensor, Tensor)>,
    /// Decoded leaf boxes (normalised), [num_leaves, 12].
    pub boxes: Option<Tensor>,
    /// Decoded symmetry parameters (normalised), [num_sym, 8].
    pub syms: Option<Tensor>,
    /// Node-type logits of every outer row, [num_down, 3].
    pub logits: Option<Tensor>,
    /// The corrector's boxes and symmetry parameters (input plus correction, normalised),
    /// when the model has one; rows as `boxes` and `syms`.
    pub fixed_boxes: Option<Tensor>,
    /// The corrector's symmetry parameters; `None` without a corrector or symmetry nodes.
    pub fixed_syms: Option<Tensor>,
}

pub(crate) fn idx(v: &[u32], dev: &Device) -> Result<Tensor> {
    Tensor::from_slice(v, v.len(), dev).map_err(ce("index"))
}

pub(crate) fn rows(v: &[f32], width: usize, dev: &Device, like: &Tensor) -> Result<Tensor> {
    Tensor::from_slice(v, (v.len() / width, width), dev)
        .and_then(|t| t.to_dtype(like.dtype()))
        .map_err(ce("input rows"))
}

/// Rows `i` of `t`. `t` may be a view (e.g. the symmetry columns narrowed out of a level's
/// output when one level holds all symmetry nodes of a batch); index-select needs contiguous
/// storage, so views are copied first (a no-op for contiguous tensors).
fn select(t: &Tensor, i: &[u32]) -> Result<Tensor> {
    let rows = idx(i, t.device())?;
    t.contiguous()
        .and_then(|t| t.index_select(&rows, 0))
        .map_err(ce("gather codes"))
}

fn cat_rows(parts: &[Tensor]) -> Result<Tensor> {
    if parts.len() == 1 {
        return Ok(parts[0].clone());
    }
    Tensor::cat(parts, 0).map_err(ce("concatenate rows"))
}

/// Applies the snapping mode to a block of parent codes.
fn snap(z: &Tensor, book: &Codebook, mode: Snap) -> Result<Tensor> {
    match mode {
        Snap::Off => Ok(z.clone()),
        Snap::Hard => Ok(book.nearest(z)?.1),
        Snap::StraightThrough => {
            let (_, q) = book.nearest(z)?;
            // z + sg(q - z)
            (q - z)
                .map(|d| d.detach())
                .and_then(|d| z + d)
                .map_err(ce("straight-through"))
        }
    }
}

/// Bottom-up pass: inner codes of every node.
pub fn encode(nets: &Nets, plan: &Plan, dev: &Device, proto: &Tensor) -> Result<Tensor> {
    let leaves = rows(&plan.leaf_boxes, BOX_SIZE, dev, proto)?;
    let mut blocks = vec![nets.enc.boxes.forward(&leaves)?];
    for lv in &plan.up {
        let table = cat_rows(&blocks)?;
        let mut out = Vec::with_capacity(2);
        if !lv.adj_left.is_empty() {
            let l = select(&table, &lv.adj_left)?;
            let r = select(&table, &lv.adj_right)?;
            out.push(nets.enc.adj.forward(&cat_cols(&[&l, &r])?)?);
        }
        if !lv.sym_child.is_empty() {
            let c = select(&table, &lv.sym_child)?;
            let s = rows(&lv.sym_params, SYM_SIZE, dev, proto)?;
            out.push(nets.enc.sym.forward(&cat_cols(&[&c, &s])?)?);
        }
        blocks.push(cat_rows(&out)?);
    }
    cat_rows(&blocks)
}

/// Top-down pass: outer codes of every node, parents snapped by `mode`.
pub fn decode_outer(
    nets: &Nets,
    cfg: &ModelConfig,
    book: &Codebook,
    plan: &Plan,
    inner: &Tensor,
    mode: Snap,
) -> Result<Tensor> {
    let dev = inner.device();
    let a = cfg.ablations;
    let mut blocks = vec![nets.dec.root.forward(&select(inner, &plan.roots_up)?)?];
    for (d, lv) in plan.down.iter().enumerate() {
        let b = &blocks[d];
        let mut out = Vec::with_capacity(3);
        if !lv.adj_parent.is_empty() {
            let p = snap(&select(b, &lv.adj_parent)?, book, mode)?;
            let li = select(inner, &lv.adj_left_up)?;
            let ri = select(inner, &lv.adj_right_up)?;
            let pi = if a.concat_parent_inner {
                Some(select(inner, &lv.adj_parent_up)?)
            } else {
                None
            };
            let input = |sib: &Tensor| {
                let mut v = vec![&p];
                if let Some(pi) = &pi {
                    v.push(pi);
                }
                if !a.no_sibling_inner {
                    v.push(sib);
                }
                cat_cols(&v)
            };
            out.push(nets.dec.adj_left.forward(&input(&ri)?)?);
            out.push(nets.dec.adj_right.forward(&input(&li)?)?);
        }
        if !lv.sym_parent.is_empty() {
            let p = snap(&select(b, &lv.sym_parent)?, book, mode)?;
            let s = rows(&lv.sym_params, SYM_SIZE, dev, inner)?;
            let mut v = vec![&p];
            let pi;
            if a.concat_parent_inner {
                pi = select(inner, &lv.sym_parent_up)?;
                v.push(&pi);
            }
            if !a.global {
                v.push(&s);
            }
            out.push(nets.dec.sym.forward(&cat_cols(&v)?)?);
        }
        blocks.push(cat_rows(&out)?);
    }
    cat_rows(&blocks)
}

/// Full pass. `heads` adds the box, symmetry and type decoders; `vq` the codebook search
/// over internal nodes.
pub fn forward(model: &super::Model, plan: &Plan, mode: Snap, heads: bool, vq: bool) -> Result<Forward> {
    let (nets, cfg, book) = (&model.nets, &model.config, &model.book);
    let (dev, proto) = (model.device(), &model.proto);
    let inner = encode(nets, plan, dev, proto)?;
    let outer = decode_outer(nets, cfg, book, plan, &inner, mode)?;
    let (mut internal, mut snapped) = (None, None);
    if vq && !plan.internal_down.is_empty() {
        let z = select(&outer, &plan.internal_down)?;
        snapped = Some(book.nearest(&z)?);
        internal = Some(z);
    }
    let (mut boxes, mut syms, mut logits) = (None, None, None);
    let (mut fixed_boxes, mut fixed_syms) = (None, None);
    if heads {
        let n = plan.num_leaves();
        let lo = select(&outer, &plan.leaf_down)?;
        let input = if cfg.ablations.no_leaf_inner {
            lo
        } else {
            let li = inner.narrow(0, 0, n).map_err(ce("leaf codes"))?;
            cat_cols(&[&li, &lo])?
        };
        boxes = Some(nets.dec.boxes.forward(&input)?);
        if !plan.sym_up.is_empty() {
            let so = select(&outer, &plan.sym_down)?;
            let input = if cfg.ablations.global {
                so
            } else {
                cat_cols(&[&select(&inner, &plan.sym_up)?, &so])?
            };
            syms = Some(nets.dec.sym_params.forward(&input)?);
        }
        logits = Some(nets.dec.classify.forward(&outer)?);
        if let Some(fix) = &nets.fix {
            let (b, s) = corrected(fix, plan, &inner, &outer, dev, proto)?;
            fixed_boxes = Some(b);
            fixed_syms = s;
        }
    }
    Ok(Forward {
        inner,
        outer,
        internal,
        snapped,
        boxes,
        syms,
        logits,
        fixed_boxes,
        fixed_syms,
    })
}

/// The corrector's outputs: every leaf's input box plus its correction, and every symmetry
/// node's input parameters plus theirs (normalised). The codes are detached: training the
/// corrector leaves the prior as it is.
pub fn corrected(
    fix: &super::nets::Corrector,
    plan: &Plan,
    inner: &Tensor,
    outer: &Tensor,
    dev: &Device,
    proto: &Tensor,
) -> Result<(Tensor, Option<Tensor>)> {
    let fe = ce("corrector");
    let n = plan.num_leaves();
    let li = inner.narrow(0, 0, n).map_err(&fe)?.detach();
    let lo = select(outer, &plan.leaf_down)?.detach();
    let lp = rows(&plan.leaf_boxes, BOX_SIZE, dev, proto)?;
    let boxes = (&lp + fix.boxes.forward(&cat_cols(&[&li, &lo, &lp])?)?).map_err(&fe)?;
    let syms = if plan.sym_up.is_empty() {
        None
    } else {
        let si = select(inner, &plan.sym_up)?.detach();
        let so = select(outer, &plan.sym_down)?.detach();
        let sp = rows(&plan.sym_params, SYM_SIZE, dev, proto)?;
        Some((&sp + fix.syms.forward(&cat_cols(&[&si, &so, &sp])?)?).map_err(&fe)?)
    };
    Ok((boxes, syms))
}

/// What the synthesis decoder predicts along given (target) trees.
pub struct SynthForward {
    /// Node-type logits (leaf, adjacency, symmetry) of every outer row, [num_down, 3].
    pub logits: Tensor,
    /// Decoded leaf boxes (normalised) in the plan's leaf order, [num_leaves, 12].
    pub boxes: Tensor,
    /// Symmetry parameters in the plan's `sym_keys` order.
    pub syms: Option<Tensor>,
}

/// Teacher-forced synthesis pass: decodes `codes` ([num_trees, 2F]) along the structure of
/// the plan's trees.
pub fn synth_forward(gen: &Synth, plan: &Plan, codes: &Tensor) -> Result<SynthForward> {
    let g = codes.dim(1).map_err(ce("synthesis"))?;
    let f = ce("synthesis");
    let mut blocks = vec![codes.clone()];
    let mut sym_preds = Vec::new();
    let mut sym_rows = Vec::new();
    let mut offset = 0u32;
    for (d, lv) in plan.down.iter().enumerate() {
        let b = &blocks[d];
        let mut out = Vec::with_capacity(3);
        if !lv.adj_parent.is_empty() {
            let o = gen.adj.forward(&select(b, &lv.adj_parent)?)?;
            out.push(o.narrow(1, 0, g).map_err(&f)?);
            out.push(o.narrow(1, g, g).map_err(&f)?);
        }
        if !lv.sym_parent.is_empty() {
            let o = gen.sym.forward(&select(b, &lv.sym_parent)?)?;
            out.push(o.narrow(1, 0, g).and_then(|c| c.tanh()).map_err(&f)?);
            sym_preds.push(o.narrow(1, g, SYM_SIZE).map_err(&f)?);
            sym_rows.extend(lv.sym_parent.iter().map(|&p| p + offset));
        }
        offset += plan.down_sizes[d] as u32;
        blocks.push(cat_rows(&out)?);
    }
    let all = cat_rows(&blocks)?;
    let logits = gen.classify.forward(&all)?;
    let boxes = gen.boxes.forward(&select(&all, &plan.leaf_down)?)?;
    let syms = if sym_preds.is_empty() {
        None
    } else {
        // Reorder from level order to the plan's symmetry order.
        let level = cat_rows(&sym_preds)?;
        let pos: std::collections::HashMap<u32, u32> =
            sym_rows.iter().enumerate().map(|(i, &r)| (r, i as u32)).collect();
        let order: Vec<u32> = plan.sym_down.iter().map(|r| pos[r]).collect();
        Some(select(&level, &order)?)
    };
    Ok(SynthForward { logits, boxes, syms })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn select_gathers_rows_of_a_narrowed_view() {
        let t = Tensor::arange(0f32, 12.0, &Device::Cpu)
            .unwrap()
            .reshape((3, 4))
            .unwrap();
        let view = t.narrow(1, 1, 2).unwrap();
        let got: Vec<Vec<f32>> = select(&view, &[2, 0]).unwrap().to_vec2().unwrap();
        assert_eq!(got, vec![vec![9.0, 10.0], vec![1.0, 2.0]]);
    }
}
