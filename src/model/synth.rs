//! Greedy decoding of the synthesis decoder: every open node of every requested substructure
//! is classified and expanded at once per level, until only leaves remain or a guard stops it.

use candle_core::{IndexOp, Tensor};

use super::fold::{idx, rows};
use super::params::ce;
use super::{box_from_params, symparams, to_f32, Model, SYM_SIZE};
use crate::error::{Error, Result};
use crate::geom::Obb;
use crate::structure::{Hierarchy, Node};

/// A synthesised substructure: a hierarchy over its own new boxes.
#[derive(Debug, Clone)]
pub struct Synthesized {
    /// Hierarchy over `boxes` (leaves numbered left to right).
    pub hierarchy: Hierarchy,
    /// The decoded boxes (denormalised: in the same frame as the boxes the model was given).
    pub boxes: Vec<Obb>,
    /// A depth or size guard forced leaves somewhere.
    pub truncated: bool,
    /// Symmetry nodes whose decoded numbers did not form a group and were dropped.
    pub dropped_symmetries: usize,
}

enum Pending {
    Open,
    Leaf(Obb),
    Adj(usize, usize),
    Sym(usize, [f32; SYM_SIZE]),
}

pub fn synthesize(model: &Model, codes: &[Vec<f32>]) -> Result<Vec<Synthesized>> {
    let g = 2 * model.config.feature;
    if let Some((i, c)) = codes.iter().enumerate().find(|(_, c)| c.len() != g) {
        return Err(Error::invalid(
            format!("synthesis code {i}"),
            format!("has {} numbers, the model needs {g}", c.len()),
        ));
    }
    if codes.iter().flatten().any(|v| !v.is_finite()) {
        return Err(Error::invalid("synthesis code", "has a NaN or infinite number"));
    }
    let (max_depth, max_nodes) = (model.config.max_depth, model.config.max_nodes);
    let gen = &model.nets.gen;
    let norm = &model.config.normalizer;
    let dev = model.device();
    let f = ce("synthesis");
    let mut arenas: Vec<Vec<Pending>> = codes.iter().map(|_| vec![Pending::Open]).collect();
    let mut truncated = vec![false; codes.len()];
    // Open nodes: (tree, arena id, depth); their codes are the rows of `cur`.
    let mut open: Vec<(usize, usize, usize)> = (0..codes.len()).map(|t| (t, 0, 1)).collect();
    let flat: Vec<f32> = codes.concat();
    let mut cur = rows(&flat, g, dev, &model.proto)?;
    while !open.is_empty() {
        let logits = to_f32(&gen.classify.forward(&cur)?)?;
        let kind: Vec<u32> = logits.argmax(1).and_then(|t| t.to_vec1()).map_err(&f)?;
        let (mut leaf_rows, mut adj_rows, mut sym_rows) = (Vec::new(), Vec::new(), Vec::new());
        // Nodes each tree will have once this level's accepted expansions are made.
        let mut sizes: Vec<usize> = arenas.iter().map(Vec::len).collect();
        for (r, &(t, _, depth)) in open.iter().enumerate() {
            let size = sizes[t];
            let mut k = kind[r];
            let grow = match k {
                1 => 2,
                2 => 1,
                _ => 0,
            };
            if k != 0 && (depth >= max_depth || size + grow > max_nodes) {
                truncated[t] = true;
                k = 0;
            }
            sizes[t] += match k {
                1 => 2,
                2 => 1,
                _ => 0,
            };
            match k {
                1 => adj_rows.push(r as u32),
                2 => sym_rows.push(r as u32),
                _ => leaf_rows.push(r as u32),
            }
        }
        if !leaf_rows.is_empty() {
            let b = gen
                .boxes
                .forward(&cur.index_select(&idx(&leaf_rows, dev)?, 0).map_err(&f)?)?;
            let b: Vec<Vec<f32>> = to_f32(&b)?.to_vec2().map_err(&f)?;
            for (&r, p) in leaf_rows.iter().zip(&b) {
                let (t, id, _) = open[r as usize];
                arenas[t][id] = Pending::Leaf(box_from_params(&norm.denorm_box(p)));
            }
        }
        let mut next_open = Vec::new();
        let mut next_codes: Vec<Tensor> = Vec::new();
        if !adj_rows.is_empty() {
            let o = gen
                .adj
                .forward(&cur.index_select(&idx(&adj_rows, dev)?, 0).map_err(&f)?)?;
            let (mut lefts, mut rights) = (Vec::new(), Vec::new());
            for &r in &adj_rows {
                let (t, id, depth) = open[r as usize];
                let l = arenas[t].len();
                arenas[t].push(Pending::Open);
                arenas[t].push(Pending::Open);
                arenas[t][id] = Pending::Adj(l, l + 1);
                lefts.push((t, l, depth + 1));
                rights.push((t, l + 1, depth + 1));
            }
            next_open.extend(lefts);
            next_open.extend(rights);
            next_codes.push(o.i((.., 0..g)).map_err(&f)?);
            next_codes.push(o.i((.., g..2 * g)).map_err(&f)?);
        }
        if !sym_rows.is_empty() {
            let o = gen
                .sym
                .forward(&cur.index_select(&idx(&sym_rows, dev)?, 0).map_err(&f)?)?;
            let params: Vec<Vec<f32>> = to_f32(&o.i((.., g..g + SYM_SIZE)).map_err(&f)?)?
                .to_vec2()
                .map_err(&f)?;
            for (&r, p) in sym_rows.iter().zip(&params) {
                let (t, id, depth) = open[r as usize];
                let c = arenas[t].len();
                arenas[t].push(Pending::Open);
                arenas[t][id] = Pending::Sym(c, norm.denorm_sym(p));
                next_open.push((t, c, depth + 1));
            }
            next_codes.push(o.i((.., 0..g)).and_then(|c| c.tanh()).map_err(&f)?);
        }
        open = next_open;
        if !open.is_empty() {
            cur = Tensor::cat(&next_codes, 0).map_err(&f)?;
        }
    }
    Ok(arenas
        .into_iter()
        .zip(truncated)
        .map(|(arena, truncated)| build(&arena, truncated))
        .collect())
}

/// Turns a decoded arena into a hierarchy over new boxes (leaves numbered left to right).
fn build(arena: &[Pending], truncated: bool) -> Synthesized {
    fn go(
        arena: &[Pending],
        id: usize,
        h: &mut Hierarchy,
        boxes: &mut Vec<Obb>,
        dropped: &mut usize,
    ) -> usize {
        match &arena[id] {
            Pending::Leaf(b) => {
                boxes.push(*b);
                h.push(Node::Leaf {
                    part: boxes.len() - 1,
                })
            }
            Pending::Open => unreachable!("every node is closed"),
            Pending::Adj(l, r) => {
                let l = go(arena, *l, h, boxes, dropped);
                let r = go(arena, *r, h, boxes, dropped);
                h.push(Node::Adj { left: l, right: r })
            }
            Pending::Sym(c, p) => {
                let first = boxes.len();
                let c = go(arena, *c, h, boxes, dropped);
                let parts = &boxes[first..];
                let center = parts.iter().map(|b| b.center).sum::<crate::geom::Vec3>() / parts.len() as f64;
                match symparams::decode_free(p, &center) {
                    Ok(symmetry) => h.push(Node::Sym {
                        child: c,
                        symmetry,
                        copies: Vec::new(),
                    }),
                    Err(_) => {
                        *dropped += 1;
                        c
                    }
                }
            }
        }
    }
    let mut h = Hierarchy {
        root: 0,
        nodes: Vec::new(),
    };
    let mut boxes = Vec::new();
    let mut dropped = 0;
    h.root = go(arena, 0, &mut h, &mut boxes, &mut dropped);
    Synthesized {
        hierarchy: h,
        boxes,
        truncated,
        dropped_symmetries: dropped,
    }
}
