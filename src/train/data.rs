//! Training samples: standalone trees (boxes + hierarchy) cut from dataset shapes.

use rand::Rng;

use crate::error::{Error, Result};
use crate::geom::Obb;
use crate::model::TreeRef;
use crate::structure::{Hierarchy, Node, NodeId, Shape};

/// A tree with its own boxes (leaf `part`s index `boxes`).
#[derive(Debug, Clone, PartialEq)]
pub struct Tree {
    pub boxes: Vec<Obb>,
    pub hierarchy: Hierarchy,
}

impl Tree {
    pub fn as_ref(&self) -> TreeRef<'_> {
        TreeRef {
            boxes: &self.boxes,
            hierarchy: &self.hierarchy,
        }
    }

    /// The shape's boxes and hierarchy (checked).
    pub fn from_shape(shape: &Shape) -> Result<Tree> {
        let h = shape
            .hierarchy
            .as_ref()
            .ok_or_else(|| Error::invalid(format!("shape {}", shape.id), "has no hierarchy to train on"))?;
        h.validate(shape.parts.len())
            .map_err(|e| Error::invalid(format!("shape {}", shape.id), e.to_string()))?;
        Ok(Tree {
            boxes: shape.boxes(),
            hierarchy: h.compacted(),
        })
    }

    /// The subtree under `id` as a standalone tree: nodes renumbered in post-order and
    /// parts renumbered in the order they are met (leaves, then symmetry copies).
    pub fn subtree(&self, id: NodeId) -> Tree {
        let h = &self.hierarchy;
        let mut nodes = Vec::new();
        let mut boxes = Vec::new();
        fn go(h: &Hierarchy, id: NodeId, src: &[Obb], nodes: &mut Vec<Node>, boxes: &mut Vec<Obb>) -> usize {
            let node = match &h.nodes[id] {
                Node::Leaf { part } => {
                    boxes.push(src[*part]);
                    Node::Leaf {
                        part: boxes.len() - 1,
                    }
                }
                Node::Adj { left, right } => {
                    let l = go(h, *left, src, nodes, boxes);
                    let r = go(h, *right, src, nodes, boxes);
                    Node::Adj { left: l, right: r }
                }
                Node::Sym {
                    child,
                    symmetry,
                    copies,
                } => {
                    let c = go(h, *child, src, nodes, boxes);
                    let copies = copies
                        .iter()
                        .map(|&p| {
                            boxes.push(src[p]);
                            boxes.len() - 1
                        })
                        .collect();
                    Node::Sym {
                        child: c,
                        symmetry: *symmetry,
                        copies,
                    }
                }
            };
            nodes.push(node);
            nodes.len() - 1
        }
        let root = go(h, id, &self.boxes, &mut nodes, &mut boxes);
        Tree {
            boxes,
            hierarchy: Hierarchy { root, nodes },
        }
    }

    /// Internal (adjacency and symmetry) nodes reachable from the root.
    pub fn internal_nodes(&self) -> Vec<NodeId> {
        self.hierarchy
            .post_order()
            .into_iter()
            .filter(|&id| !matches!(self.hierarchy.nodes[id], Node::Leaf { .. }))
            .collect()
    }

    /// Number of leaves under each node (0 for unreachable nodes).
    pub fn leaf_counts(&self) -> Vec<usize> {
        let h = &self.hierarchy;
        let mut n = vec![0; h.nodes.len()];
        for id in h.post_order() {
            n[id] = match h.nodes[id] {
                Node::Leaf { .. } => 1,
                _ => h.nodes[id].children().map(|c| n[c]).sum(),
            };
        }
        n
    }

    /// A random internal node with at least `min_leaves` leaves under it; the root when none
    /// qualifies, and `None` for a tree that is a single leaf.
    pub fn random_internal(&self, min_leaves: usize, rng: &mut impl Rng) -> Option<NodeId> {
        let counts = self.leaf_counts();
        let cands: Vec<NodeId> = self
            .internal_nodes()
            .into_iter()
            .filter(|&id| counts[id] >= min_leaves)
            .collect();
        if cands.is_empty() {
            return self.internal_nodes().last().copied();
        }
        Some(cands[rng.random_range(0..cands.len())])
    }
}

/// Training trees of a dataset split: every shape with a hierarchy. Returns the trees and
/// the ids of shapes skipped (no hierarchy).
pub fn trees_of(shapes: &[Shape]) -> Result<(Vec<Tree>, Vec<String>)> {
    let mut trees = Vec::with_capacity(shapes.len());
    let mut skipped = Vec::new();
    for s in shapes {
        if s.hierarchy.is_none() {
            skipped.push(s.id.clone());
            continue;
        }
        trees.push(Tree::from_shape(s)?);
    }
    Ok((trees, skipped))
}

/// Fisher-Yates shuffle with our RNG (so a seed fixes the order on every platform).
pub fn shuffle<T>(v: &mut [T], rng: &mut impl Rng) {
    for i in (1..v.len()).rev() {
        v.swap(i, rng.random_range(0..=i));
    }
}

/// Refs of a slice of trees.
pub fn refs(trees: &[Tree]) -> Vec<TreeRef<'_>> {
    trees.iter().map(Tree::as_ref).collect()
}
