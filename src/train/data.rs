//! Training samples: standalone trees (boxes + hierarchy) cut from dataset shapes.

use rand::Rng;

use crate::error::{Error, Result};
use crate::geom::{Obb, Vec3};
use crate::io::dataset::DatasetIndex;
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
/// ([`crate::compose::network::canonical_boxes`]).
pub fn canonical_box(b: &Obb) -> Obb {
    let reference = Obb::from_frame(Vec3::zeros(), Vec3::repeat(1.0), Vec3::y(), Vec3::z());
    b.relabeled_like(&reference)
}

/// The part of `index` whose shapes are of `category`; an error names the categories there
/// are when none is.
pub fn select_category(index: &DatasetIndex, category: &str) -> Result<DatasetIndex> {
    let mut out = index.clone();
    out.shapes.retain(|e| e.category.as_deref() == Some(category));
    if out.shapes.is_empty() {
        let mut cats: Vec<&str> = index
            .shapes
            .iter()
            .map(|e| e.category.as_deref().unwrap_or("(none)"))
            .collect();
        cats.sort_unstable();
        cats.dedup();
        return Err(Error::invalid(
            format!("dataset from {}", index.source),
            format!(
                "has no shape of category {category:?} (it has {})",
                cats.join(", ")
            ),
        ));
    }
    Ok(out)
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::io::dataset::{IndexEntry, Split};

    #[test]
    fn canonical_box_puts_axis_one_up_and_keeps_the_points() {
        // A ShapeAssembly-style reflected leg: axis 1 along -x, axis 2 up.
        let b = Obb::from_frame(
            Vec3::new(0.3, -0.4, 0.1),
            Vec3::new(0.1, 0.7, 0.09),
            -Vec3::x(),
            Vec3::y(),
        );
        let c = canonical_box(&b);
        assert!((c.axes[0] - Vec3::y()).norm() < 1e-12);
        assert!((c.axes[1] - Vec3::z()).norm() < 1e-12);
        assert!((c.lengths - Vec3::new(0.7, 0.09, 0.1)).norm() < 1e-12);
        assert!(b.corner_distance(&c) < 1e-12);
        // Its unreflected twin gets the same 12 numbers up to the center.
        let twin = Obb::from_frame(b.center, b.lengths, Vec3::x(), Vec3::y());
        assert!(canonical_box(&twin).max_param_diff(&c) < 1e-12);
    }

    #[test]
    fn select_category_keeps_one_category_and_names_the_others() {
        let entry = |id: &str, cat: Option<&str>| IndexEntry {
            id: id.into(),
            file: format!("shapes/{id}.json"),
            split: Split::Train,
            category: cat.map(str::to_string),
            parts: 3,
        };
        let index = DatasetIndex {
            format: crate::io::dataset::INDEX_FORMAT.into(),
            version: crate::io::dataset::INDEX_VERSION,
            kind: "shapeassembly".into(),
            source: "sa".into(),
            split_rule: String::new(),
            shapes: vec![
                entry("chair-1", Some("chair")),
                entry("table-1", Some("table")),
                entry("chair-2", Some("chair")),
                entry("x", None),
            ],
            skipped: Vec::new(),
        };
        let chairs = select_category(&index, "chair").unwrap();
        let ids: Vec<&str> = chairs.shapes.iter().map(|e| e.id.as_str()).collect();
        assert_eq!(ids, ["chair-1", "chair-2"]);
        let err = select_category(&index, "lamp").unwrap_err().to_string();
        assert!(
            err.contains("\"lamp\"") && err.contains("(none), chair, table"),
            "{err}"
        );
    }
}
