//! The trained SCORES [`Model`] as the composition's prior, adjuster and synthesiser.

use super::optimize::{Adjustment, CompositionModel, Substructure};
use super::resample::NodeScorer;
use crate::error::{Error, Result};
use crate::geom::Obb;
use crate::model::{Model, TreeRef};
use crate::structure::{Hierarchy, Node, NodeId};

impl NodeScorer for Model {
    fn node_errors(&self, boxes: &[Obb], hierarchies: &[Hierarchy]) -> Result<Vec<Vec<f64>>> {
        self.vq_errors(boxes, hierarchies)
    }
}

impl CompositionModel for Model {
    fn adjust(&self, boxes: &[Obb], h: &Hierarchy) -> Result<Adjustment> {
        let tree = TreeRef { boxes, hierarchy: h };
        let out = Model::adjust(self, &[tree], true)?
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

    fn synthesize(&self, boxes: &[Obb], h: &Hierarchy, node: NodeId) -> Result<Substructure> {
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
