//! Reconstruction residuals: how far one pass of the autoencoder moves each substructure's
//! boxes. This is the plausibility score of models without a substructure prior (the No-VQ
//! ablation and the global baseline): a denoising autoencoder moves inputs toward the data it
//! was trained on, so a large move means an input far from it.

use crate::error::Result;
use crate::geom::Obb;
use crate::structure::{Hierarchy, Node};

use super::{Model, TreeRef};

/// Squared L2 distance of the 12 GRASS numbers of two boxes.
fn box_sq(a: &Obb, b: &Obb) -> f64 {
    let (p, q) = (a.to_params(), b.to_params());
    p.iter().zip(&q).map(|(u, v)| (u - v).powi(2)).sum()
}

/// Per node, the mean over the leaves below it of the squared box move in `moved` against
/// `boxes`; 0 at leaves (like VQ errors) and at unreachable nodes.
pub fn node_residuals(h: &Hierarchy, boxes: &[Obb], moved: &[Obb]) -> Vec<f64> {
    let n = h.nodes.len();
    let (mut sum, mut count) = (vec![0.0; n], vec![0usize; n]);
    let mut out = vec![0.0; n];
    for id in h.post_order() {
        match &h.nodes[id] {
            Node::Leaf { part } => {
                sum[id] = box_sq(&boxes[*part], &moved[*part]);
                count[id] = 1;
            }
            node => {
                for c in node.children() {
                    sum[id] += sum[c];
                    count[id] += count[c];
                }
                out[id] = sum[id] / count[id].max(1) as f64;
            }
        }
    }
    out
}

impl Model {
    /// Reconstruction residual of every node of every tree of a forest (see
    /// [`node_residuals`]): one [`Model::adjust`] pass, snapped when the model has a codebook
    /// prior. Indexed like [`Model::vq_errors_forest`].
    pub fn residuals_forest(&self, forest: &[TreeRef]) -> Result<Vec<Vec<f64>>> {
        let adjusted = self.adjust(forest, !self.config.ablations.no_vq)?;
        Ok(forest
            .iter()
            .zip(&adjusted)
            .map(|(t, a)| node_residuals(t.hierarchy, t.boxes, &a.boxes))
            .collect())
    }

    /// [`Model::residuals_forest`] for many candidate hierarchies over the same boxes.
    pub fn residuals(&self, boxes: &[Obb], hierarchies: &[Hierarchy]) -> Result<Vec<Vec<f64>>> {
        let forest: Vec<TreeRef> = hierarchies
            .iter()
            .map(|h| TreeRef { boxes, hierarchy: h })
            .collect();
        self.residuals_forest(&forest)
    }

    /// The node errors composition minimises: E_VQ for SCORES and its architecture ablations,
    /// reconstruction residuals for models without a substructure prior (`no_vq`, `global`).
    pub fn plausibility_errors(&self, boxes: &[Obb], hierarchies: &[Hierarchy]) -> Result<Vec<Vec<f64>>> {
        if self.config.ablations.no_vq {
            self.residuals(boxes, hierarchies)
        } else {
            self.vq_errors(boxes, hierarchies)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geom::Vec3;

    fn unit(x: f64) -> Obb {
        Obb::from_frame(
            Vec3::new(x, 0.0, 0.0),
            Vec3::new(1.0, 1.0, 1.0),
            Vec3::x(),
            Vec3::y(),
        )
    }

    #[test]
    fn residuals_average_leaf_moves_per_node() {
        let mut h = Hierarchy::leaf(0);
        let a = 0;
        let b = h.push(Node::Leaf { part: 1 });
        let ab = h.push(Node::Adj { left: a, right: b });
        let c = h.push(Node::Leaf { part: 2 });
        h.root = h.push(Node::Adj { left: ab, right: c });
        let boxes = [unit(0.0), unit(1.0), unit(2.0)];
        // Leaf 1 moves by 0.5 along x (0.25 squared), leaf 2 by 1 (1.0 squared).
        let moved = [unit(0.0), unit(1.5), unit(3.0)];
        let r = node_residuals(&h, &boxes, &moved);
        assert_eq!(r[a], 0.0);
        assert_eq!(r[c], 0.0);
        assert!((r[ab] - 0.125).abs() < 1e-12, "{}", r[ab]);
        assert!((r[h.root] - 1.25 / 3.0).abs() < 1e-12, "{}", r[h.root]);
    }
}
