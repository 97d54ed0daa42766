//! Trees as the networks see them: boxes and a hierarchy over them ([`Tree`]), the one box
//! labelling rule training and composition share ([`canonical_box`], [`canonical_boxes`]) and
//! the normaliser fitted to training trees ([`fit_normalizer`]).

use rand::Rng;

use crate::error::{Error, Result};
use crate::geom::{Obb, Vec3};
use crate::model::config::{Normalizer, BOX_SIZE, SYM_SIZE};
use crate::model::{symparams, TreeRef};
use crate::structure::{Hierarchy, Node, NodeId, Shape};

/// A tree with its own boxes (leaf `part`s index `boxes`).
#[derive(Debug, Clone, PartialEq)]
pub struct Tree {
    /// Boxes, indexed by the leaves' `part` ([`canonical_box`] labelling when built by
    /// [`Tree::from_shape`]).
    pub boxes: Vec<Obb>,
    /// The hierarchy over `boxes`.
    pub hierarchy: Hierarchy,
}

impl Tree {
    /// A borrowed view of this tree, the form in which the model takes forests.
    pub fn as_ref(&self) -> TreeRef<'_> {
        TreeRef {
            boxes: &self.boxes,
            hierarchy: &self.hierarchy,
        }
    }

    /// The shape's boxes, each in its [`canonical_box`] labeling, and hierarchy (checked).
    pub fn from_shape(shape: &Shape) -> Result<Tree> {
        let h = shape
            .hierarchy
            .as_ref()
            .ok_or_else(|| Error::invalid(format!("shape {}", shape.id), "has no hierarchy to train on"))?;
        h.validate(shape.parts.len())
            .map_err(|e| Error::invalid(format!("shape {}", shape.id), e.to_string()))?;
        Ok(Tree {
            boxes: shape.boxes().iter().map(canonical_box).collect(),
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

/// `b` as the same point set labeled the GRASS way: of its 24 right-handed labelings, the one
/// whose first axis is closest to up (+y) and second to +z. Datasets label boxes differently
/// (GRASS puts axis 1 up; ShapeAssembly cuboids have axis 1 along x, and reflected copies
/// flip it), while the networks see the 12 numbers: one labeling for every box makes equal
/// boxes equal inputs. Composition relabels its boxes likewise
/// ([`canonical_boxes`]).
pub fn canonical_box(b: &Obb) -> Obb {
    let reference = Obb::from_frame(Vec3::zeros(), Vec3::repeat(1.0), Vec3::y(), Vec3::z());
    b.relabeled_like(&reference)
}

/// Every box of `boxes` in its [`canonical_box`] labelling: what the networks are given, in
/// training and in composition alike.
pub fn canonical_boxes(boxes: &[Obb]) -> Vec<Obb> {
    boxes.iter().map(canonical_box).collect()
}

/// Refs of a slice of trees.
pub fn refs(trees: &[Tree]) -> Vec<TreeRef<'_>> {
    trees.iter().map(Tree::as_ref).collect()
}

/// Normaliser fitted to the leaf boxes and symmetry nodes of the training trees.
pub fn fit_normalizer(trees: &[Tree]) -> Normalizer {
    let mut b = Vec::new();
    let mut s = Vec::new();
    for t in trees {
        let h = &t.hierarchy;
        for id in h.post_order() {
            match h.nodes[id] {
                Node::Leaf { part } => {
                    let p: [f32; BOX_SIZE] = t.boxes[part].to_params().map(|v| v as f32);
                    b.push(p);
                }
                Node::Sym { .. } => {
                    let p: [f32; SYM_SIZE] = symparams::encode(h, &t.boxes, id).unwrap();
                    s.push(p);
                }
                Node::Adj { .. } => {}
            }
        }
    }
    Normalizer::fit(&b, &s)
}
