//! Model configuration: layer sizes, codebook settings, ablation switches and the input
//! normalisation statistics. Everything here is plain data saved as JSON beside the weights,
//! so a checkpoint says exactly which network it holds.

use crate::error::{Error, Result};
use serde::{Deserialize, Serialize};

/// Number of GRASS box parameters (center, lengths, axis 1, axis 2).
pub const BOX_SIZE: usize = 12;
/// Number of GRASS symmetry parameters.
pub const SYM_SIZE: usize = 8;

/// Switches for the paper's ablations ("Exact composition", Figure 13). All off = full SCORES.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Ablations {
    /// Outer codes come from the parent's outer code alone (no sibling inner code).
    pub no_sibling_inner: bool,
    /// Outer codes are decoded from the parent's inner and outer codes concatenated.
    pub concat_parent_inner: bool,
    /// Leaf boxes are decoded from the leaf's outer code only.
    pub no_leaf_inner: bool,
    /// No substructure prior: no snapping, no commitment loss and no clean/noisy VQ-error
    /// hinge in stage 2 (the codebook is still fitted by its moving averages, so VQ errors stay
    /// defined for evaluation, but composition scores nodes by reconstruction residuals).
    pub no_vq: bool,
    /// The GRASS-style global autoencoder baseline: decoding sees the root code alone. On top
    /// of `no_sibling_inner`, `no_leaf_inner` and `no_vq` (which it requires), the symmetry
    /// decoder gets no input symmetry parameters and symmetry parameters are decoded from the
    /// node's outer code only, so nothing of the input reaches the decoder but the root code.
    pub global: bool,
}

impl Ablations {
    /// The switches of the global denoising autoencoder baseline ([`Ablations::global`]).
    pub fn global_dae() -> Self {
        Ablations {
            no_sibling_inner: true,
            concat_parent_inner: false,
            no_leaf_inner: true,
            no_vq: true,
            global: true,
        }
    }

    /// Checks that the switches combine into a network.
    pub fn validate(&self) -> Result<()> {
        if self.global && *self != Self::global_dae() {
            return Err(Error::invalid(
                "model config",
                "the global ablation needs no_sibling_inner, no_leaf_inner and no_vq on and \
                 concat_parent_inner off (decoding sees the root code only)",
            ));
        }
        Ok(())
    }
}

/// Per-parameter mean and standard deviation of the network inputs. Boxes and symmetry
/// parameters of GRASS shapes mix scales (centers ~0.5, thin lengths ~0.02, unit axes), so the
/// networks see standardised values and decode standardised values.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Normalizer {
    /// Mean of each of the 12 box parameters over the training leaves.
    pub box_mean: [f32; BOX_SIZE],
    /// Standard deviation of each box parameter (at least `1e-3` when fitted).
    pub box_std: [f32; BOX_SIZE],
    /// Mean of each of the 8 symmetry parameters over the training symmetry nodes.
    pub sym_mean: [f32; SYM_SIZE],
    /// Standard deviation of each symmetry parameter (at least `1e-3` when fitted).
    pub sym_std: [f32; SYM_SIZE],
}

impl Default for Normalizer {
    fn default() -> Self {
        Normalizer {
            box_mean: [0.0; BOX_SIZE],
            box_std: [1.0; BOX_SIZE],
            sym_mean: [0.0; SYM_SIZE],
            sym_std: [1.0; SYM_SIZE],
        }
    }
}

impl Normalizer {
    /// Statistics of the given rows; a deviation below `1e-3` is raised to it so that constant
    /// parameters (e.g. the unused eighth symmetry number) do not blow up.
    pub fn fit(boxes: &[[f32; BOX_SIZE]], syms: &[[f32; SYM_SIZE]]) -> Self {
        fn stats<const N: usize>(rows: &[[f32; N]]) -> ([f32; N], [f32; N]) {
            let mut mean = [0.0f64; N];
            let mut var = [0.0f64; N];
            if rows.is_empty() {
                return ([0.0; N], [1.0; N]);
            }
            for r in rows {
                for k in 0..N {
                    mean[k] += r[k] as f64;
                }
            }
            mean.iter_mut().for_each(|m| *m /= rows.len() as f64);
            for r in rows {
                for k in 0..N {
                    var[k] += (r[k] as f64 - mean[k]).powi(2);
                }
            }
            let std = var.map(|v| ((v / rows.len() as f64).sqrt()).max(1e-3) as f32);
            (mean.map(|m| m as f32), std)
        }
        let (box_mean, box_std) = stats(boxes);
        let (sym_mean, sym_std) = stats(syms);
        Normalizer {
            box_mean,
            box_std,
            sym_mean,
            sym_std,
        }
    }

    /// Standardises box parameters: `(p - mean) / std`, parameter by parameter.
    pub fn norm_box(&self, p: &[f32; BOX_SIZE]) -> [f32; BOX_SIZE] {
        std::array::from_fn(|k| (p[k] - self.box_mean[k]) / self.box_std[k])
    }

    /// Undoes [`Normalizer::norm_box`] on the first 12 numbers of `p` (panics on fewer).
    pub fn denorm_box(&self, p: &[f32]) -> [f32; BOX_SIZE] {
        std::array::from_fn(|k| p[k] * self.box_std[k] + self.box_mean[k])
    }

    /// Standardises symmetry parameters: `(p - mean) / std`, parameter by parameter.
    pub fn norm_sym(&self, p: &[f32; SYM_SIZE]) -> [f32; SYM_SIZE] {
        std::array::from_fn(|k| (p[k] - self.sym_mean[k]) / self.sym_std[k])
    }

    /// Undoes [`Normalizer::norm_sym`] on the first 8 numbers of `p` (panics on fewer).
    pub fn denorm_sym(&self, p: &[f32]) -> [f32; SYM_SIZE] {
        std::array::from_fn(|k| p[k] * self.sym_std[k] + self.sym_mean[k])
    }

    fn validate(&self) -> Result<()> {
        let all = self
            .box_mean
            .iter()
            .chain(&self.box_std)
            .chain(&self.sym_mean)
            .chain(&self.sym_std);
        if all.clone().any(|v| !v.is_finite()) {
            return Err(Error::invalid(
                "model config",
                "normaliser has a NaN or infinite value",
            ));
        }
        if self.box_std.iter().chain(&self.sym_std).any(|&s| s <= 0.0) {
            return Err(Error::invalid(
                "model config",
                "normaliser has a non-positive deviation",
            ));
        }
        Ok(())
    }
}

/// Sizes and switches of the SCORES networks.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ModelConfig {
    /// Length of inner and outer codes (GRASS: 80).
    pub feature: usize,
    /// Width of hidden layers (GRASS: 200).
    pub hidden: usize,
    /// Codebook entries K.
    pub codebook: usize,
    /// Commitment weight beta of the VQ-VAE loss.
    pub commitment: f32,
    /// Decay of the codebook's exponential moving averages.
    pub ema_decay: f32,
    /// Synthesis: most levels a decoded substructure may have.
    pub max_depth: usize,
    /// Synthesis: most nodes a decoded substructure may have.
    pub max_nodes: usize,
    /// Ablation switches (all off for full SCORES).
    pub ablations: Ablations,
    /// Standardisation of the network inputs (identity by default; training fits it with
    /// [`crate::model::fit_normalizer`]).
    pub normalizer: Normalizer,
    /// Category of the shapes the model was trained on (`chair`, `table`...), when known.
    pub category: Option<String>,
    /// The model has a corrector ([`super::nets::Corrector`]): local adjustment adds a
    /// predicted correction to each input box and symmetry instead of decoding them afresh.
    pub corrector: bool,
    /// How far one adjustment pass moves the boxes of clean training shapes that need no
    /// adjustment (the mean corner distance of a box to its adjusted self over the shape
    /// diagonal; by default the 99th percentile over shapes). Composition treats an adjustment that
    /// moves a shape no more than this as reconstruction noise and leaves the shape as it is.
    /// `None`: not measured (every adjustment is tried). Set by `scores train --stage calibrate`.
    pub adjust_floor: Option<f64>,
}

impl Default for ModelConfig {
    fn default() -> Self {
        ModelConfig {
            feature: 64,
            hidden: 128,
            codebook: 128,
            commitment: 0.25,
            ema_decay: 0.99,
            max_depth: 10,
            max_nodes: 64,
            ablations: Ablations::default(),
            normalizer: Normalizer::default(),
            category: None,
            corrector: false,
            adjust_floor: None,
        }
    }
}

impl ModelConfig {
    /// Checks the numbers a model can be built from.
    pub fn validate(&self) -> Result<()> {
        let bad = |m: String| Err(Error::invalid("model config", m));
        if !(1..=4096).contains(&self.feature) {
            return bad(format!("feature size {} must be 1..=4096", self.feature));
        }
        if !(1..=8192).contains(&self.hidden) {
            return bad(format!("hidden size {} must be 1..=8192", self.hidden));
        }
        if !(1..=65536).contains(&self.codebook) {
            return bad(format!("codebook size {} must be 1..=65536", self.codebook));
        }
        if !(self.commitment.is_finite() && self.commitment >= 0.0) {
            return bad(format!("commitment {} must be >= 0", self.commitment));
        }
        if !(self.ema_decay > 0.0 && self.ema_decay < 1.0) {
            return bad(format!("ema decay {} must be in (0, 1)", self.ema_decay));
        }
        if self.max_depth == 0 || self.max_nodes == 0 {
            return bad("synthesis guards must be positive".into());
        }
        self.ablations.validate()?;
        self.normalizer.validate()
    }
}
