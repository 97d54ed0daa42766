//! Stand-in models: composition driven by geometry alone, for tests and for checking what the
//! learned prior adds. [`Uniform`] scores every internal node the same and moves nothing, so
//! only the physical energy terms, attachment and structural edits act.

use super::optimize::{Adjustment, CompositionModel, Substructure};
use super::resample::NodeScorer;
use crate::error::{Error, Result};
use crate::geom::Obb;
use crate::structure::{Hierarchy, Node, NodeId};

/// A model without opinions: every internal node errs `internal_error` (leaves 0), an
/// adjustment leaves every box where it is, and decoding a substructure is an error (so keep
/// [`ComposeOptions::synthesis_candidates`](super::ComposeOptions::synthesis_candidates) at its
/// default 0; structural edits still add and remove parts).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Uniform {
    /// The error of every internal node (0: every substructure is perfect).
    pub internal_error: f64,
}

impl Uniform {
    /// Every substructure perfect: composition keeps the assembled boxes unless geometry acts.
    pub const STILL: Uniform = Uniform { internal_error: 0.0 };
    /// Every internal node errs 1: only the physical terms tell configurations apart.
    pub const FLAT: Uniform = Uniform { internal_error: 1.0 };
}

impl NodeScorer for Uniform {
    fn node_errors(&self, _boxes: &[Obb], hierarchies: &[Hierarchy]) -> Result<Vec<Vec<f64>>> {
        Ok(hierarchies
            .iter()
            .map(|h| {
                h.nodes
                    .iter()
                    .map(|n| {
                        if matches!(n, Node::Leaf { .. }) {
                            0.0
                        } else {
                            self.internal_error
                        }
                    })
                    .collect()
            })
            .collect())
    }
}

impl CompositionModel for Uniform {
    fn adjust(&self, boxes: &[Obb], h: &Hierarchy) -> Result<Adjustment> {
        Ok(Adjustment {
            boxes: boxes.iter().map(|b| Some(*b)).collect(),
            symmetries: vec![None; h.nodes.len()],
        })
    }

    fn synthesize(&self, _boxes: &[Obb], _h: &Hierarchy, _node: NodeId) -> Result<Substructure> {
        Err(Error::invalid("stand-in model", "has no synthesis decoder"))
    }
}
