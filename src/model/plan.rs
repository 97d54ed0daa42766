//! Index plans for dynamic batching ("folding"): a forest of hierarchies is laid out level by
//! level so that every network runs once per level over all trees.
//!
//! Bottom-up, the inner-code table is the concatenation of blocks: block 0 holds every leaf
//! of every tree, block h the adjacency then symmetry nodes of height h. Top-down, the
//! outer-code table is built by depth: block 0 holds the roots (in tree order), block d+1 the
//! left children of block d's adjacency nodes, then their right children, then the children of
//! its symmetry nodes. Every index is plain Rust; the tensor side only gathers and concatenates.

use crate::error::{Error, Result};
use crate::geom::Obb;
use crate::structure::{Hierarchy, Node, NodeType};

use super::config::{Normalizer, BOX_SIZE, SYM_SIZE};
use super::symparams;

/// One tree of a forest: its boxes (indexed by the leaves' `part`) and its hierarchy.
#[derive(Clone, Copy)]
pub struct TreeRef<'a> {
    /// Boxes of the tree, indexed by the leaves' `part`.
    pub boxes: &'a [Obb],
    /// The hierarchy over `boxes`.
    pub hierarchy: &'a Hierarchy,
}

/// Nodes of one height, bottom-up. Children are rows of the inner table built so far.
#[derive(Debug, Clone, Default)]
pub struct UpLevel {
    /// Inner rows of the left children of this height's adjacency nodes.
    pub adj_left: Vec<u32>,
    /// Inner rows of their right children (same order).
    pub adj_right: Vec<u32>,
    /// Inner rows of the children of this height's symmetry nodes.
    pub sym_child: Vec<u32>,
    /// Normalised symmetry parameters, `sym_child.len() * 8`.
    pub sym_params: Vec<f32>,
}

/// Children of the nodes of one depth, top-down. Parents are positions in that depth's block.
#[derive(Debug, Clone, Default)]
pub struct DownLevel {
    /// Position in the depth's block of each adjacency node (its two children are decoded from it).
    pub adj_parent: Vec<u32>,
    /// Inner rows of the parents (for the parent-concatenation ablation).
    pub adj_parent_up: Vec<u32>,
    /// Inner rows of the left and right children (each is the other's sibling).
    pub adj_left_up: Vec<u32>,
    /// Inner rows of the right children (same order as `adj_left_up`).
    pub adj_right_up: Vec<u32>,
    /// Position in the depth's block of each symmetry node.
    pub sym_parent: Vec<u32>,
    /// Inner rows of those symmetry nodes (for the parent-concatenation ablation).
    pub sym_parent_up: Vec<u32>,
    /// Their normalised symmetry parameters, `sym_parent.len() * 8`.
    pub sym_params: Vec<f32>,
}

/// Where one node of one tree sits in the batched tables.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Slot {
    /// Row in the inner-code (bottom-up) table.
    pub up: u32,
    /// Row in the outer-code (top-down) table.
    pub down: u32,
}

/// The batched layout of a forest.
#[derive(Debug, Clone)]
pub struct Plan {
    /// Number of trees in the forest.
    pub num_trees: usize,
    /// Normalised leaf boxes in inner-table order, `num_leaves * 12`.
    pub leaf_boxes: Vec<f32>,
    /// One level per height 1, 2, ... (height 0, the leaves, is `leaf_boxes`).
    pub up: Vec<UpLevel>,
    /// Rows of the inner-code table: every node reachable from a root, over all trees.
    pub num_up: usize,
    /// Inner rows of the roots, in tree order (= outer rows 0..num_trees).
    pub roots_up: Vec<u32>,
    /// One level per depth whose nodes have children, from the roots down.
    pub down: Vec<DownLevel>,
    /// Size of each depth block of the outer table.
    pub down_sizes: Vec<usize>,
    /// Rows of the outer-code table (equal to `num_up`).
    pub num_down: usize,
    /// Per tree, per node id: its rows (`None` for nodes unreachable from the root).
    pub slots: Vec<Vec<Option<Slot>>>,
    /// Leaves: inner rows are 0..num_leaves; `leaf_down[i]` is leaf i's outer row.
    pub leaf_down: Vec<u32>,
    /// (tree, node) of each leaf, in inner-table order.
    pub leaf_keys: Vec<(usize, usize)>,
    /// Symmetry nodes: inner and outer rows, (tree, node), normalised parameters.
    pub sym_up: Vec<u32>,
    /// Outer rows of the symmetry nodes (same order as `sym_up`).
    pub sym_down: Vec<u32>,
    /// (tree, node id) of each symmetry node.
    pub sym_keys: Vec<(usize, usize)>,
    /// Normalised symmetry parameters of each symmetry node, 8 per node.
    pub sym_params: Vec<f32>,
    /// Internal (adjacency and symmetry) nodes: outer rows and (tree, node).
    pub internal_down: Vec<u32>,
    /// (tree, node id) of each internal node, in `internal_down` order.
    pub internal_keys: Vec<(usize, usize)>,
    /// Node type (0 leaf, 1 adj, 2 sym) of every outer row.
    pub types_down: Vec<u32>,
}

/// Every tree's hierarchy is valid over its boxes and every box parameter is finite.
pub(crate) fn check_forest(trees: &[TreeRef]) -> Result<()> {
    for (t, tr) in trees.iter().enumerate() {
        tr.hierarchy
            .validate(tr.boxes.len())
            .map_err(|e| Error::invalid(format!("tree {t}"), e.to_string()))?;
        for (i, b) in tr.boxes.iter().enumerate() {
            if b.to_params().iter().any(|v| !v.is_finite()) {
                return Err(Error::invalid(
                    format!("tree {t} box {i}"),
                    "a parameter is NaN or infinite",
                ));
            }
        }
    }
    Ok(())
}

impl Plan {
    /// Number of leaves over all trees (the first rows of the inner table).
    pub fn num_leaves(&self) -> usize {
        self.leaf_keys.len()
    }

    /// Number of nodes reachable from the roots, over all trees.
    pub fn num_nodes(&self) -> usize {
        self.num_down
    }

    /// Lays out a forest. Every hierarchy must be a valid tree over its boxes.
    pub fn new(trees: &[TreeRef], norm: &Normalizer) -> Result<Plan> {
        struct Info {
            height: usize,
        }
        let mut infos: Vec<Vec<Option<Info>>> = Vec::with_capacity(trees.len());
        let mut max_h = 0;
        check_forest(trees)?;
        for tr in trees {
            let h = tr.hierarchy;
            let mut info: Vec<Option<Info>> = (0..h.nodes.len()).map(|_| None).collect();
            for id in h.post_order() {
                let height = h.nodes[id]
                    .children()
                    .map(|c| info[c].as_ref().map_or(0, |i| i.height + 1))
                    .max()
                    .unwrap_or(0);
                max_h = max_h.max(height);
                info[id] = Some(Info { height });
            }
            infos.push(info);
        }

        // Bottom-up layout.
        let mut slots: Vec<Vec<Option<Slot>>> = trees
            .iter()
            .map(|t| vec![None; t.hierarchy.nodes.len()])
            .collect();
        let mut up_row: Vec<Vec<u32>> = trees
            .iter()
            .map(|t| vec![u32::MAX; t.hierarchy.nodes.len()])
            .collect();
        let mut by_height: Vec<Vec<(usize, usize)>> = vec![Vec::new(); max_h + 1];
        for (t, tr) in trees.iter().enumerate() {
            for id in tr.hierarchy.post_order() {
                by_height[infos[t][id].as_ref().unwrap().height].push((t, id));
            }
        }
        let mut leaf_boxes = Vec::new();
        let mut leaf_keys = Vec::new();
        let mut next = 0u32;
        for &(t, id) in &by_height[0] {
            let Node::Leaf { part } = trees[t].hierarchy.nodes[id] else {
                unreachable!("height 0 is a leaf")
            };
            let p = trees[t].boxes[part].to_params().map(|v| v as f32);
            leaf_boxes.extend_from_slice(&norm.norm_box(&p));
            leaf_keys.push((t, id));
            up_row[t][id] = next;
            next += 1;
        }
        let mut up = Vec::with_capacity(max_h);
        for level in by_height.iter().skip(1) {
            let mut lv = UpLevel::default();
            let (mut adj, mut sym) = (Vec::new(), Vec::new());
            for &(t, id) in level {
                match trees[t].hierarchy.nodes[id] {
                    Node::Adj { left, right } => {
                        lv.adj_left.push(up_row[t][left]);
                        lv.adj_right.push(up_row[t][right]);
                        adj.push((t, id));
                    }
                    Node::Sym { child, .. } => {
                        lv.sym_child.push(up_row[t][child]);
                        let p = symparams::encode(trees[t].hierarchy, trees[t].boxes, id)
                            .expect("a symmetry node");
                        lv.sym_params.extend_from_slice(&norm.norm_sym(&p));
                        sym.push((t, id));
                    }
                    Node::Leaf { .. } => unreachable!("leaves have height 0"),
                }
            }
            for (t, id) in adj.into_iter().chain(sym) {
                up_row[t][id] = next;
                next += 1;
            }
            up.push(lv);
        }
        let num_up = next as usize;

        // Top-down layout.
        let mut down_row: Vec<Vec<u32>> = trees
            .iter()
            .map(|t| vec![u32::MAX; t.hierarchy.nodes.len()])
            .collect();
        let mut block: Vec<(usize, usize)> = trees
            .iter()
            .enumerate()
            .map(|(t, tr)| (t, tr.hierarchy.root))
            .collect();
        let roots_up = block.iter().map(|&(t, id)| up_row[t][id]).collect();
        let mut down = Vec::new();
        let mut down_sizes = Vec::new();
        let mut types_down = Vec::new();
        let mut next = 0u32;
        while !block.is_empty() {
            for &(t, id) in &block {
                down_row[t][id] = next;
                next += 1;
                types_down.push(trees[t].hierarchy.nodes[id].node_type() as u32);
            }
            down_sizes.push(block.len());
            let mut lv = DownLevel::default();
            let (mut lefts, mut rights, mut syms) = (Vec::new(), Vec::new(), Vec::new());
            for (pos, &(t, id)) in block.iter().enumerate() {
                let h = trees[t].hierarchy;
                match h.nodes[id] {
                    Node::Adj { left, right } => {
                        lv.adj_parent.push(pos as u32);
                        lv.adj_parent_up.push(up_row[t][id]);
                        lv.adj_left_up.push(up_row[t][left]);
                        lv.adj_right_up.push(up_row[t][right]);
                        lefts.push((t, left));
                        rights.push((t, right));
                    }
                    Node::Sym { child, .. } => {
                        lv.sym_parent.push(pos as u32);
                        lv.sym_parent_up.push(up_row[t][id]);
                        let p = symparams::encode(h, trees[t].boxes, id).expect("a symmetry node");
                        lv.sym_params.extend_from_slice(&norm.norm_sym(&p));
                        syms.push((t, child));
                    }
                    Node::Leaf { .. } => {}
                }
            }
            block = lefts.into_iter().chain(rights).chain(syms).collect();
            if !block.is_empty() {
                down.push(lv);
            }
        }
        let num_down = next as usize;
        debug_assert_eq!(num_down, num_up);

        let mut leaf_down = Vec::with_capacity(leaf_keys.len());
        for &(t, id) in &leaf_keys {
            leaf_down.push(down_row[t][id]);
        }
        let (mut sym_up, mut sym_down, mut sym_keys, mut sym_params) =
            (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        let (mut internal_down, mut internal_keys) = (Vec::new(), Vec::new());
        for (t, tr) in trees.iter().enumerate() {
            for id in tr.hierarchy.post_order() {
                slots[t][id] = Some(Slot {
                    up: up_row[t][id],
                    down: down_row[t][id],
                });
                match tr.hierarchy.nodes[id].node_type() {
                    NodeType::Leaf => {}
                    ty => {
                        internal_down.push(down_row[t][id]);
                        internal_keys.push((t, id));
                        if ty == NodeType::Sym {
                            sym_up.push(up_row[t][id]);
                            sym_down.push(down_row[t][id]);
                            sym_keys.push((t, id));
                            let p = symparams::encode(tr.hierarchy, tr.boxes, id).unwrap();
                            sym_params.extend_from_slice(&norm.norm_sym(&p));
                        }
                    }
                }
            }
        }
        Ok(Plan {
            num_trees: trees.len(),
            leaf_boxes,
            up,
            num_up,
            roots_up,
            down,
            down_sizes,
            num_down,
            slots,
            leaf_down,
            leaf_keys,
            sym_up,
            sym_down,
            sym_keys,
            sym_params,
            internal_down,
            internal_keys,
            types_down,
        })
    }

    /// Normalised target boxes for the leaves and target symmetry parameters, read from
    /// other boxes over the same hierarchies (the clean version of a noisy forest).
    pub fn targets(&self, targets: &[TreeRef], norm: &Normalizer) -> Result<(Vec<f32>, Vec<f32>)> {
        if targets.len() != self.num_trees {
            return Err(Error::invalid(
                "targets",
                format!("{} target trees for {} trees", targets.len(), self.num_trees),
            ));
        }
        let mut boxes = Vec::with_capacity(self.leaf_keys.len() * BOX_SIZE);
        for &(t, id) in &self.leaf_keys {
            let Node::Leaf { part } = targets[t]
                .hierarchy
                .nodes
                .get(id)
                .cloned()
                .ok_or_else(|| Error::invalid(format!("target tree {t}"), "has another structure"))?
            else {
                return Err(Error::invalid(
                    format!("target tree {t}"),
                    "has another structure",
                ));
            };
            let b = targets[t]
                .boxes
                .get(part)
                .ok_or_else(|| Error::invalid(format!("target tree {t}"), format!("has no box {part}")))?;
            boxes.extend_from_slice(&norm.norm_box(&b.to_params().map(|v| v as f32)));
        }
        let mut syms = Vec::with_capacity(self.sym_keys.len() * SYM_SIZE);
        for &(t, id) in &self.sym_keys {
            let p = symparams::encode(targets[t].hierarchy, targets[t].boxes, id)
                .ok_or_else(|| Error::invalid(format!("target tree {t}"), "has another structure"))?;
            syms.extend_from_slice(&norm.norm_sym(&p));
        }
        Ok((boxes, syms))
    }
}
