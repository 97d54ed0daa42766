//! The trained SCORES [`Model`] as the composition's prior, adjuster and synthesiser.

use super::optimize::{Adjustment, CompositionModel, Substructure};
use super::resample::NodeScorer;
use crate::error::{Error, Result};
use crate::geom::Obb;
use crate::model::{canonical_boxes, Model, TreeRef};
use crate::structure::{Hierarchy, Node, NodeId};

/// Node errors are E_VQ, or for a model without a substructure prior (the No-VQ ablation, the
/// global baseline) the reconstruction residual of each substructure
/// ([`Model::plausibility_errors`]).
impl NodeScorer for Model {
    fn node_errors(&self, boxes: &[Obb], hierarchies: &[Hierarchy]) -> Result<Vec<Vec<f64>>> {
        self.plausibility_errors(&canonical_boxes(boxes), hierarchies)
    }
}

impl CompositionModel for Model {
    fn adjust(&self, boxes: &[Obb], h: &Hierarchy) -> Result<Adjustment> {
        let boxes = &canonical_boxes(boxes)[..];
        let tree = TreeRef { boxes, hierarchy: h };
        // No-VQ models decode raw outer codes (`forward` never snaps them).
        let out = Model::adjust(self, &[tree], !self.config.ablations.no_vq)?
            .pop()
            .ok_or_else(|| Error::invalid("adjustment", "the model returned no tree"))?;
        let mut adj = Adjustment {
            boxes: vec![None; boxes.len()],
            symmetries: vec![None; h.nodes.len()],
        };
        for node in &h.nodes {
            if let Node::Leaf { part } = node {
                adj.boxes[*part] = Some(out.boxes[*part]);
            }
        }
        for (id, _, sym) in out.symmetries {
            adj.symmetries[id] = Some(sym);
        }
        Ok(adj)
    }

    fn adjustment_floor(&self) -> Option<f64> {
        self.config.adjust_floor
    }

    fn refuses_synthesis(&self) -> Option<Error> {
        // The global baseline has no synthesis decoder: it cannot add or remove parts.
        self.config.ablations.global.then(super::baseline::no_synthesis)
    }

    fn synthesize(&self, boxes: &[Obb], h: &Hierarchy, node: NodeId) -> Result<Substructure> {
        if let Some(e) = self.refuses_synthesis() {
            return Err(e);
        }
        let boxes = &canonical_boxes(boxes)[..];
        let tree = TreeRef { boxes, hierarchy: h };
        let codes = self.synthesis_codes(&[tree], &[node])?;
        let s = Model::synthesize(self, &codes)?
            .pop()
            .ok_or_else(|| Error::invalid("synthesis", "the model returned no substructure"))?;
        Ok(Substructure {
            boxes: s.boxes,
            hierarchy: s.hierarchy,
        })
    }
}
