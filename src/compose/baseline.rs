//! The GRASS-style global denoising autoencoder as a composition model (the paper's "denoising
//! version of GRASS", Section 5): one code for the whole shape, no substructure prior.
//!
//! The network is a [`Model`] trained with [`Ablations::global_dae`] (`scores train --baseline
//! global`): the encoder is SCORES's, the decoder unfolds the root code alone along the current
//! hierarchy (no inner codes of nodes or siblings, no input symmetry parameters, no codebook
//! snapping). As a [`CompositionModel`]:
//! - `adjust` is one encode/decode pass of the whole shape;
//! - node errors (the energy composition minimises and hierarchy inference ranks by) are the
//!   reconstruction residuals of that pass: per internal node, the mean squared move of the 12
//!   GRASS numbers of its leaves ([`crate::model::residual`]). A denoising autoencoder moves
//!   implausible inputs more, and no codebook is consulted;
//! - it cannot add or remove parts: `synthesize` is an error, so compose it with
//!   `eta_threshold = 1` ([`GlobalDae::options`]), i.e. exact composition. (Handing the
//!   subtree back unchanged would not be a no-op: splicing makes implied symmetry instances
//!   explicit parts, which would count as added parts.)
//!
//! GRASS itself is a single pass: compose with `iterations = 1` and `resample = false` for that
//! reading; more iterations apply the pass repeatedly, each kept only when it lowers the
//! residual energy, with hierarchy inference by residuals in between.

use std::path::Path;

use super::optimize::{Adjustment, ComposeOptions, CompositionModel, Substructure};
use super::resample::NodeScorer;
use crate::error::{Error, Result};
use crate::geom::Obb;
use crate::model::{Ablations, Model};
use crate::structure::{Hierarchy, NodeId};

/// The global denoising autoencoder baseline.
#[derive(Clone)]
pub struct GlobalDae {
    /// The model, trained with [`Ablations::global_dae`].
    pub model: Model,
}

impl GlobalDae {
    /// Wraps a model trained as the global baseline; any other model is refused.
    pub fn new(model: Model) -> Result<Self> {
        if model.config.ablations != Ablations::global_dae() {
            return Err(Error::invalid(
                "global baseline",
                "the model was not trained with `scores train --baseline global`",
            ));
        }
        Ok(GlobalDae { model })
    }

    /// Loads a model folder written by `scores train --baseline global`.
    pub fn load(dir: impl AsRef<Path>) -> Result<Self> {
        let dir = dir.as_ref();
        Self::new(Model::load(dir)?).map_err(|e| e.in_file(dir.join(crate::model::CONFIG_FILE)))
    }
}

impl NodeScorer for GlobalDae {
    fn node_errors(&self, boxes: &[Obb], hierarchies: &[Hierarchy]) -> Result<Vec<Vec<f64>>> {
        // The model's own scorer: reconstruction residuals for a model without a prior.
        self.model.node_errors(boxes, hierarchies)
    }
}

impl CompositionModel for GlobalDae {
    fn adjust(&self, boxes: &[Obb], h: &Hierarchy) -> Result<Adjustment> {
        CompositionModel::adjust(&self.model, boxes, h)
    }

    fn refuses_synthesis(&self) -> Option<Error> {
        Some(no_synthesis())
    }

    fn synthesize(&self, boxes: &[Obb], h: &Hierarchy, node: NodeId) -> Result<Substructure> {
        CompositionModel::synthesize(&self.model, boxes, h, node)
    }
}

impl GlobalDae {
    /// `base` with re-synthesis switched off (eta_T = 1), the only setting this model composes
    /// with.
    pub fn options(base: &ComposeOptions) -> ComposeOptions {
        ComposeOptions {
            eta_threshold: 1.0,
            ..base.clone()
        }
    }
}

/// The error a model without a synthesis decoder answers re-synthesis with.
pub(crate) fn no_synthesis() -> Error {
    Error::invalid(
        "synthesis",
        "the global autoencoder baseline has no synthesis decoder and cannot add or remove parts; \
         compose it with eta_threshold = 1",
    )
}

/// The composition model stored in a folder: [`GlobalDae`] for the global baseline, the
/// SCORES [`Model`] (or one of its ablations) otherwise.
pub fn load_composition_model(dir: impl AsRef<Path>) -> Result<Box<dyn CompositionModel + Send + Sync>> {
    let model = Model::load(dir)?;
    if model.config.ablations.global {
        Ok(Box::new(GlobalDae::new(model)?))
    } else {
        Ok(Box::new(model))
    }
}
