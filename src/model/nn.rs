//! Small building blocks: a linear layer stored input-major (so a batch is one plain matmul)
//! and multi-layer perceptrons with tanh activations.

use candle_core::Tensor;

use super::params::{ce, ParamStore};
use crate::error::Result;

/// `y = x W + b` with `W` of shape `[in, out]`.
#[derive(Clone)]
pub struct Linear {
    w: Tensor,
    b: Tensor,
}

impl Linear {
    /// A layer from `input` to `output` numbers, its weight `{name}.w` and bias `{name}.b`
    /// registered in `ps`, uniform in +-1/sqrt(input).
    pub fn new(ps: &mut ParamStore, name: &str, input: usize, output: usize) -> Result<Self> {
        // PyTorch's default: uniform in +-1/sqrt(fan_in).
        let bound = 1.0 / (input as f64).sqrt();
        Ok(Linear {
            w: ps.uniform(&format!("{name}.w"), &[input, output], bound)?,
            b: ps.uniform(&format!("{name}.b"), &[output], bound)?,
        })
    }

    pub(crate) fn weight(&self) -> &Tensor {
        &self.w
    }

    pub(crate) fn bias(&self) -> &Tensor {
        &self.b
    }

    /// Applies the layer to the rows of `x`: `[n, input]` -> `[n, output]`.
    pub fn forward(&self, x: &Tensor) -> Result<Tensor> {
        x.matmul(&self.w)
            .and_then(|y| y.broadcast_add(&self.b))
            .map_err(ce("linear layer"))
    }
}

/// Output activation of an MLP.
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
pub enum Out {
    /// Codes live in (-1, 1), as in GRASS.
    Tanh,
    /// Regression targets (standardised boxes) and logits.
    Linear,
}

/// Linear layers with tanh between them (and `out` after the last).
#[derive(Clone)]
pub struct Mlp {
    layers: Vec<Linear>,
    out: Out,
}

impl Mlp {
    /// `sizes` = input, hidden..., output.
    pub fn new(ps: &mut ParamStore, name: &str, sizes: &[usize], out: Out) -> Result<Self> {
        let layers = sizes
            .windows(2)
            .enumerate()
            .map(|(i, w)| Linear::new(ps, &format!("{name}.{i}"), w[0], w[1]))
            .collect::<Result<Vec<_>>>()?;
        Ok(Mlp { layers, out })
    }

    pub(crate) fn layers(&self) -> &[Linear] {
        &self.layers
    }

    /// Whether tanh follows the last layer too.
    pub(crate) fn tanh_out(&self) -> bool {
        self.out == Out::Tanh
    }

    /// Runs the rows of `x` (`[n, input]`) through every layer, tanh between layers (and after
    /// the last for [`Out::Tanh`]).
    pub fn forward(&self, x: &Tensor) -> Result<Tensor> {
        let mut h = x.clone();
        let last = self.layers.len() - 1;
        for (i, l) in self.layers.iter().enumerate() {
            h = l.forward(&h)?;
            if i < last || self.out == Out::Tanh {
                h = h.tanh().map_err(ce("tanh"))?;
            }
        }
        Ok(h)
    }
}

/// Concatenates code blocks along the feature axis.
pub fn cat_cols(parts: &[&Tensor]) -> Result<Tensor> {
    if parts.len() == 1 {
        return Ok(parts[0].clone());
    }
    Tensor::cat(parts, 1).map_err(ce("concatenate codes"))
}
