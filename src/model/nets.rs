//! The SCORES modules. Parameter names start with the part of the model they belong to
//! (`enc.`, `dec.`, `vq.`, `gen.`) so each training stage can pick what it updates.

use super::config::{ModelConfig, BOX_SIZE, SYM_SIZE};
use super::nn::{Mlp, Out};
use super::params::ParamStore;
use crate::error::Result;

/// Bottom-up inner-code encoders f_enc^box and f_enc^in (adjacency, symmetry).
#[derive(Clone)]
pub struct Encoder {
    /// 12 box numbers -> code (two layers).
    pub boxes: Mlp,
    /// [left, right] -> parent (two hidden layers).
    pub adj: Mlp,
    /// [generator, 8 symmetry numbers] -> parent (two hidden layers).
    pub sym: Mlp,
}

/// Top-down outer-code decoders f_dec^out, the root's outer code, and the heads.
#[derive(Clone)]
pub struct Decoder {
    /// Root inner code -> root outer code.
    pub root: Mlp,
    /// [parent outer, right sibling inner] -> left child outer.
    pub adj_left: Mlp,
    /// [parent outer, left sibling inner] -> right child outer.
    pub adj_right: Mlp,
    /// [parent outer, 8 symmetry numbers] -> generator outer: the group plays the sibling.
    pub sym: Mlp,
    /// [leaf inner, leaf outer] -> 12 box numbers.
    pub boxes: Mlp,
    /// [node inner, node outer] -> 8 symmetry numbers.
    pub sym_params: Mlp,
    /// Outer code -> leaf / adjacency / symmetry logits.
    pub classify: Mlp,
}

/// The synthesis decoder f_dec^gen over codes [inner, outer] of length 2F.
#[derive(Clone)]
pub struct Synth {
    /// Code -> leaf / adjacency / symmetry logits (the node's type).
    pub classify: Mlp,
    /// Parent -> [left, right] (tanh, 4F).
    pub adj: Mlp,
    /// Parent -> [generator (2F, tanh applied after), 8 numbers].
    pub sym: Mlp,
    /// Leaf code -> 12 box numbers (normalised).
    pub boxes: Mlp,
}

/// The corrector: from a node's inner and outer codes and its own input numbers, a correction
/// to those numbers (boxes and symmetry parameters, normalised). Where a substructure is
/// already plausible it learns to answer zero, so adjustment leaves it alone; the plain box
/// decoder reconstructs every box afresh, with its reconstruction error.
#[derive(Clone)]
pub struct Corrector {
    /// [leaf inner, leaf outer, 12 input numbers] -> correction of the 12 numbers.
    pub boxes: Mlp,
    /// [node inner, node outer, 8 input numbers] -> correction of the 8 numbers.
    pub syms: Mlp,
}

impl Corrector {
    /// A corrector sized by `c`, its fresh parameters (`fix.box`, `fix.sym`) registered in `ps`.
    pub fn new(ps: &mut ParamStore, c: &ModelConfig) -> Result<Self> {
        let (f, h) = (c.feature, c.hidden);
        Ok(Corrector {
            boxes: Mlp::new(ps, "fix.box", &[2 * f + BOX_SIZE, h, h, BOX_SIZE], Out::Linear)?,
            syms: Mlp::new(ps, "fix.sym", &[2 * f + SYM_SIZE, h, SYM_SIZE], Out::Linear)?,
        })
    }
}

/// Every network of a model; which inputs each decoder sees follows the config's ablations.
#[derive(Clone)]
pub struct Nets {
    /// Bottom-up encoders (parameters `enc.`).
    pub enc: Encoder,
    /// Top-down decoders and heads (parameters `dec.`).
    pub dec: Decoder,
    /// The synthesis decoder (parameters `gen.`).
    pub gen: Synth,
    /// Present when the config asks for a corrector.
    pub fix: Option<Corrector>,
}

impl Nets {
    /// Builds every network sized and switched by `c` (the corrector when `c.corrector`), with
    /// fresh parameters registered in `ps`; errors when a parameter name is taken.
    pub fn new(ps: &mut ParamStore, c: &ModelConfig) -> Result<Self> {
        let (f, h) = (c.feature, c.hidden);
        let a = c.ablations;
        let enc = Encoder {
            boxes: Mlp::new(ps, "enc.box", &[BOX_SIZE, h, f], Out::Tanh)?,
            adj: Mlp::new(ps, "enc.adj", &[2 * f, h, h, f], Out::Tanh)?,
            sym: Mlp::new(ps, "enc.sym", &[f + SYM_SIZE, h, h, f], Out::Tanh)?,
        };
        let parent_in = if a.concat_parent_inner { f } else { 0 };
        let sibling = if a.no_sibling_inner { 0 } else { f };
        let leaf_in = if a.no_leaf_inner { f } else { 2 * f };
        // The global baseline decodes from the root code alone.
        let sym_in = if a.global { 0 } else { SYM_SIZE };
        let sym_params_in = if a.global { f } else { 2 * f };
        let dec = Decoder {
            root: Mlp::new(ps, "dec.root", &[f, h, f], Out::Tanh)?,
            adj_left: Mlp::new(ps, "dec.adj_left", &[f + parent_in + sibling, h, f], Out::Tanh)?,
            adj_right: Mlp::new(ps, "dec.adj_right", &[f + parent_in + sibling, h, f], Out::Tanh)?,
            sym: Mlp::new(ps, "dec.sym", &[f + parent_in + sym_in, h, f], Out::Tanh)?,
            boxes: Mlp::new(ps, "dec.box", &[leaf_in, h, BOX_SIZE], Out::Linear)?,
            sym_params: Mlp::new(ps, "dec.sym_params", &[sym_params_in, h, SYM_SIZE], Out::Linear)?,
            classify: Mlp::new(ps, "dec.classify", &[f, h, 3], Out::Linear)?,
        };
        let g = 2 * f;
        let gen = Synth {
            classify: Mlp::new(ps, "gen.classify", &[g, h, 3], Out::Linear)?,
            adj: Mlp::new(ps, "gen.adj", &[g, 2 * h, 2 * g], Out::Tanh)?,
            sym: Mlp::new(ps, "gen.sym", &[g, 2 * h, g + SYM_SIZE], Out::Linear)?,
            boxes: Mlp::new(ps, "gen.box", &[g, h, BOX_SIZE], Out::Linear)?,
        };
        let fix = if c.corrector {
            Some(Corrector::new(ps, c)?)
        } else {
            None
        };
        Ok(Nets { enc, dec, gen, fix })
    }
}
