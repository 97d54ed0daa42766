//! Training of SCORES (paper, Algorithm 1): a VQ-VAE on clean hierarchies, denoising
//! fine-tuning with the codebook frozen, and the synthesis decoder on substructures with a
//! missing or redundant part. Runs are checkpointed after every epoch and resume exactly:
//! every epoch draws from its own RNG stream derived from the seed.

pub mod adam;
pub mod data;
pub mod eval;
pub mod losses;
pub mod noise;
mod plot;
mod run;
pub use crate::model::synthetic;

pub use crate::model::fit_normalizer;
pub use data::Tree;
pub use eval::{adjustment_floor, evaluate, EvalReport};
pub use noise::NoiseConfig;
pub use run::{bench, train, BenchReport, LogRow, TrainOptions, TrainOutcome};

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::io::dataset::stable_hash;

/// The training stages: the paper's three, and the corrector.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Stage {
    /// Stage 1: the VQ-VAE (encoder, decoder, codebook) reconstructing clean shapes and subtrees.
    Vqvae,
    /// Stage 2: encoder and decoder fine-tuned on noisy substructures, codebook frozen.
    Denoise,
    /// Stage 3: the synthesis decoder, on substructures with a missing or duplicated part.
    Synth,
    /// The corrector ([`crate::model::nets::Corrector`]): everything else frozen, it learns
    /// to leave clean substructures alone and to move noisy, merged and cross-shape ones back.
    Fix,
}

impl Stage {
    /// Every stage in training order, the order of [`TrainConfig`]'s per-stage arrays.
    pub const ALL: [Stage; 4] = [Stage::Vqvae, Stage::Denoise, Stage::Synth, Stage::Fix];

    /// Lower-case name, as in logs, file names (`loss_<name>.png`) and serialised configs.
    pub fn name(self) -> &'static str {
        match self {
            Stage::Vqvae => "vqvae",
            Stage::Denoise => "denoise",
            Stage::Synth => "synth",
            Stage::Fix => "fix",
        }
    }

    /// Position in [`Stage::ALL`]: the index into `TrainConfig::epochs` and `lr`.
    pub fn index(self) -> usize {
        self as usize
    }
}

/// Everything a training run depends on besides the data (saved with the checkpoint).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TrainConfig {
    /// Seeds the initial weights and every epoch's RNG (see [`epoch_rng`]).
    pub seed: u64,
    /// Epochs of the VQ-VAE, denoising, synthesis and corrector stages.
    pub epochs: [usize; 4],
    /// Trees per optimisation step.
    pub batch: usize,
    /// Adam learning rate of each stage.
    pub lr: [f64; 4],
    /// Weight of the box-parameter mean squared error in every stage's loss.
    pub w_box: f64,
    /// Weight of the symmetry-parameter mean squared error in every stage's loss.
    pub w_sym: f64,
    /// Weight of the node-type cross-entropy in stages 1 and 2 (four times this in stage 3).
    pub w_type: f64,
    /// Stage 1: standalone subtrees added per shape and epoch (besides the whole shape).
    pub subtrees_per_shape: usize,
    /// Stage 2: weight of the hinge relu(ratio * E_clean - E_noisy) on the root VQ errors
    /// of each clean/noisy pair of a substructure (the SCORES demo's contrastive term).
    pub contrastive: f64,
    /// Stage 2: the `ratio` of that hinge, how many times the clean error the noisy one must be.
    pub contrastive_ratio: f64,
    /// Stage 2: also push every noisy root's E_VQ above this value (0 = off).
    pub contrastive_margin: f64,
    /// Stage 2: apply the hinge to the mean E_VQ over internal nodes too.
    pub contrastive_nodes: bool,
    /// Stage 2 and 3: samples per shape and epoch.
    pub samples_per_shape: usize,
    /// Stage 2: share of the denoising samples that are whole shapes (the rest are random
    /// substructures). The global baseline trains on whole shapes only (1.0).
    pub whole_share: f64,
    /// Stage 3: largest substructure (in leaves) to re-synthesise.
    pub synth_max_leaves: usize,
    /// Corrector stage: shares of the samples that are clean (to be left alone) and
    /// cross-shape hybrids ([`noise::crossed`]); the rest are noisy or merged as in stage 2.
    pub fix_clean_share: f64,
    /// Corrector stage: share of the samples that are cross-shape hybrids (see `fix_clean_share`).
    pub fix_cross_share: f64,
    /// How the noisy samples of stage 2 and the corrector stage are corrupted.
    pub noise: NoiseConfig,
}

impl Default for TrainConfig {
    fn default() -> Self {
        TrainConfig {
            seed: 1,
            epochs: [40, 40, 20, 30],
            batch: 64,
            lr: [1e-3, 5e-4, 1e-3, 1e-3],
            w_box: 1.0,
            w_sym: 0.5,
            w_type: 0.1,
            subtrees_per_shape: 1,
            contrastive: 1.0,
            contrastive_ratio: 2.0,
            contrastive_margin: 1.0,
            contrastive_nodes: true,
            samples_per_shape: 2,
            whole_share: 0.25,
            synth_max_leaves: 12,
            fix_clean_share: 0.3,
            fix_cross_share: 0.4,
            noise: NoiseConfig::default(),
        }
    }
}

/// The RNG of one epoch of one stage: a pure function of the seed, so a resumed run draws
/// exactly what an uninterrupted one would.
pub fn epoch_rng(seed: u64, stage: Stage, epoch: usize) -> ChaCha8Rng {
    let key = format!("scores-train/{}/{epoch}", stage.name());
    ChaCha8Rng::seed_from_u64(stable_hash(key.as_bytes(), seed))
}
