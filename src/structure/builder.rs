//! Hierarchy construction from bare boxes (stub: a left-leaning chain; to be written).

use super::{Hierarchy, Node};
use crate::geom::Obb;

/// Tolerances of the builder.
#[derive(Debug, Clone, Default)]
pub struct BuildOptions {}

/// Builds a binary hierarchy over `boxes` (part i = box i). Deterministic.
/// Panics if `boxes` is empty.
pub fn build_hierarchy(boxes: &[Obb], _opts: &BuildOptions) -> Hierarchy {
    assert!(!boxes.is_empty(), "build_hierarchy needs at least one box");
    let mut h = Hierarchy::leaf(0);
    for i in 1..boxes.len() {
        let leaf = h.push(Node::Leaf { part: i });
        h.root = h.push(Node::Adj {
            left: h.root,
            right: leaf,
        });
    }
    h
}
