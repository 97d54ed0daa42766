//! Binary part hierarchies: leaves (one part each), adjacency nodes (two children) and
//! symmetry nodes (one generator child plus a symmetry group).

use crate::error::{Error, Result};
use crate::geom::Symmetry;
use serde::{Deserialize, Serialize};

/// Index of a node in [`Hierarchy::nodes`].
pub type NodeId = usize;

/// Most levels a hierarchy may have (real shapes have under 20; walks stay iterative, but
/// a bound keeps crafted files from costing unbounded time).
pub const MAX_DEPTH: usize = 2048;
/// Most groups with implied instances nested inside one another (real shapes: 2).
pub const MAX_SYMMETRY_NESTING: usize = 3;
/// Most boxes a shape may place, symmetry instances included.
pub const MAX_PLACED_BOXES: usize = 50_000;

/// The node types of GRASS/SCORES. Numbering matches the GRASS op codes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum NodeType {
    /// [`Node::Leaf`]: one part.
    Leaf = 0,
    /// [`Node::Adj`]: two adjacent substructures.
    Adj = 1,
    /// [`Node::Sym`]: a generator repeated by a symmetry group.
    Sym = 2,
}

/// One node of a [`Hierarchy`]; children are ids into [`Hierarchy::nodes`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "lowercase", deny_unknown_fields)]
pub enum Node {
    /// One part.
    Leaf {
        /// Index of the part in [`Shape::parts`](super::Shape::parts).
        part: usize,
    },
    /// Two adjacent substructures.
    Adj {
        /// First child.
        left: NodeId,
        /// Second child (a different node from `left`).
        right: NodeId,
    },
    /// A generator substructure repeated by a symmetry group. With empty `copies` the instances
    /// are implied, as in GRASS. Otherwise `copies` lists the parts that realise them (each has
    /// its own box and mesh, e.g. the real legs of a scanned chair): with `G =
    /// all_parts(child)` ([`Hierarchy::all_parts`]), `copies[(k - 1) * G.len() + j]` realises
    /// instance `k` (1..count) of generator part `G[j]`. A generator with explicit copies may
    /// hold no group with implied instances (those instances would be neither parts nor
    /// implied by anything for the copies).
    Sym {
        /// The generator substructure.
        child: NodeId,
        /// The group repeating the generator.
        symmetry: Symmetry,
        /// Part indices realising instances 1.. of the generator's parts; empty when implied.
        #[serde(default, skip_serializing_if = "Vec::is_empty")]
        copies: Vec<usize>,
    },
}

impl Node {
    /// Which of the three kinds this node is.
    pub fn node_type(&self) -> NodeType {
        match self {
            Node::Leaf { .. } => NodeType::Leaf,
            Node::Adj { .. } => NodeType::Adj,
            Node::Sym { .. } => NodeType::Sym,
        }
    }

    /// Child ids, left first.
    pub fn children(&self) -> impl Iterator<Item = NodeId> {
        let (a, b) = match *self {
            Node::Leaf { .. } => (None, None),
            Node::Adj { left, right } => (Some(left), Some(right)),
            Node::Sym { child, .. } => (Some(child), None),
        };
        a.into_iter().chain(b)
    }
}

/// A tree stored as an arena; `root` is the top node.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Hierarchy {
    /// Id of the top node in `nodes`.
    pub root: NodeId,
    /// The arena; a valid hierarchy reaches every node from `root` exactly once.
    pub nodes: Vec<Node>,
}

impl Hierarchy {
    /// A hierarchy of a single leaf.
    pub fn leaf(part: usize) -> Self {
        Hierarchy {
            root: 0,
            nodes: vec![Node::Leaf { part }],
        }
    }

    /// Parts `0..n` (at least one) joined left to right by adjacency nodes: `((0, 1), 2) ...`.
    pub fn chain(n: usize) -> Self {
        let mut h = Hierarchy::leaf(0);
        for p in 1..n {
            let l = h.push(Node::Leaf { part: p });
            h.root = h.push(Node::Adj {
                left: h.root,
                right: l,
            });
        }
        h
    }

    /// Appends a node and returns its id.
    pub fn push(&mut self, node: Node) -> NodeId {
        self.nodes.push(node);
        self.nodes.len() - 1
    }

    /// The node with id `id` (panics when `id` is not a node).
    pub fn node(&self, id: NodeId) -> &Node {
        &self.nodes[id]
    }

    /// Checks the tree invariants against a shape with `num_parts` parts (and the limits
    /// [`MAX_DEPTH`], [`MAX_SYMMETRY_NESTING`], [`MAX_PLACED_BOXES`]): ids in range, every node
    /// reachable from the root exactly once, and every part covered exactly once (as a leaf or a
    /// symmetry copy). Non-empty `copies` must hold `(count - 1) * G` parts for a generator of
    /// `G` parts, and that generator may hold no group with implied instances.
    pub fn validate(&self, num_parts: usize) -> Result<()> {
        let n = self.nodes.len();
        let ctx = |id: NodeId| format!("hierarchy node {id}");
        if n == 0 {
            return Err(Error::invalid("hierarchy", "has no nodes"));
        }
        if self.root >= n {
            return Err(Error::invalid(
                "hierarchy",
                format!("root {} is not a node (there are {n})", self.root),
            ));
        }
        // Pass 1: the arena is a tree under the root.
        let mut seen = vec![false; n];
        let mut stack = vec![self.root];
        while let Some(id) = stack.pop() {
            if seen[id] {
                return Err(Error::invalid(
                    ctx(id),
                    "is reached twice (the hierarchy is not a tree)",
                ));
            }
            seen[id] = true;
            let node = &self.nodes[id];
            if let Node::Adj { left, right } = node {
                if left == right {
                    return Err(Error::invalid(ctx(id), "both children are the same node"));
                }
            }
            for c in node.children() {
                if c >= n {
                    return Err(Error::invalid(
                        ctx(id),
                        format!("child {c} is not a node (there are {n})"),
                    ));
                }
                stack.push(c);
            }
        }
        if let Some(id) = seen.iter().position(|s| !s) {
            return Err(Error::invalid(ctx(id), "is not reachable from the root"));
        }

        // Pass 2, children first: symmetry groups, copy counts and part coverage.
        let mut covered: Vec<Option<NodeId>> = vec![None; num_parts];
        let mut cover = |part: usize, by: NodeId| -> Result<()> {
            match covered.get_mut(part) {
                None => Err(Error::invalid(
                    ctx(by),
                    format!("part {part} does not exist (shape has {num_parts} parts)"),
                )),
                Some(Some(prev)) => Err(Error::invalid(
                    ctx(by),
                    format!("part {part} is already covered by node {prev}"),
                )),
                Some(slot) => {
                    *slot = Some(by);
                    Ok(())
                }
            }
        };
        // Limits first: a crafted file must not make any later walk deep or huge.
        if let Some(d) = self.depths().into_iter().max().filter(|&d| d >= MAX_DEPTH) {
            return Err(Error::invalid(
                "hierarchy",
                format!("is {} levels deep; at most {MAX_DEPTH} are supported", d + 1),
            ));
        }
        let mut nesting = vec![0usize; n];
        let mut placed = vec![0u64; n];
        for id in self.post_order() {
            let (nest, count) = match &self.nodes[id] {
                Node::Leaf { .. } => (0, 1),
                Node::Adj { left, right } => (
                    nesting[*left].max(nesting[*right]),
                    placed[*left].saturating_add(placed[*right]),
                ),
                Node::Sym {
                    child,
                    symmetry,
                    copies,
                } => {
                    if copies.is_empty() {
                        (
                            nesting[*child] + 1,
                            placed[*child].saturating_mul(symmetry.count() as u64),
                        )
                    } else {
                        (
                            nesting[*child],
                            placed[*child].saturating_add(copies.len() as u64),
                        )
                    }
                }
            };
            if nest > MAX_SYMMETRY_NESTING {
                return Err(Error::invalid(
                    ctx(id),
                    format!(
                        "nests groups with implied instances {nest} deep; at most \
                         {MAX_SYMMETRY_NESTING} are supported"
                    ),
                ));
            }
            if count > MAX_PLACED_BOXES as u64 {
                return Err(Error::invalid(
                    ctx(id),
                    format!(
                        "places more than {MAX_PLACED_BOXES} boxes (symmetry instances \
                         included); at most that many are supported"
                    ),
                ));
            }
            nesting[id] = nest;
            placed[id] = count;
        }

        // Explicit parts under each node, and a group with implied instances under it if any.
        let mut parts_under = vec![0usize; n];
        let mut implied_under: Vec<Option<NodeId>> = vec![None; n];
        for id in self.post_order() {
            match &self.nodes[id] {
                Node::Leaf { part } => {
                    parts_under[id] = 1;
                    cover(*part, id)?;
                }
                Node::Adj { left, right } => {
                    parts_under[id] = parts_under[*left] + parts_under[*right];
                    implied_under[id] = implied_under[*left].or(implied_under[*right]);
                }
                Node::Sym {
                    child,
                    symmetry,
                    copies,
                } => {
                    symmetry
                        .validated()
                        .map_err(|e| Error::invalid(ctx(id), e.to_string()))?;
                    let g = parts_under[*child];
                    parts_under[id] = g + copies.len();
                    if copies.is_empty() {
                        implied_under[id] = Some(id);
                        continue;
                    }
                    if let Some(inner) = implied_under[*child] {
                        return Err(Error::invalid(
                            ctx(id),
                            format!(
                                "has symmetry copies but its generator holds node {inner}, a \
                                 group with implied instances (give that group copies too)"
                            ),
                        ));
                    }
                    let c = symmetry.count() as usize;
                    if copies.len() != (c - 1) * g {
                        return Err(Error::invalid(
                            ctx(id),
                            format!(
                                "{} copies for a group of {c} instances over a generator of {g} \
                                 part(s): expected (instances - 1) x (generator parts) = {}",
                                copies.len(),
                                (c - 1) * g
                            ),
                        ));
                    }
                    for &p in copies {
                        cover(p, id)?;
                    }
                }
            }
        }
        if let Some(p) = covered.iter().position(|c| c.is_none()) {
            return Err(Error::invalid(
                "hierarchy",
                format!("part {p} is not covered by any node"),
            ));
        }
        Ok(())
    }

    /// Node ids children-before-parents (left subtree, right subtree, node).
    pub fn post_order(&self) -> Vec<NodeId> {
        self.post_order_from(self.root)
    }

    /// [`Hierarchy::post_order`] of the subtree under `id`.
    pub fn post_order_from(&self, id: NodeId) -> Vec<NodeId> {
        let mut out = Vec::new();
        let mut stack = vec![(id, false)];
        while let Some((id, expanded)) = stack.pop() {
            if expanded {
                out.push(id);
                continue;
            }
            stack.push((id, true));
            let kids: Vec<_> = self.nodes[id].children().collect();
            for c in kids.into_iter().rev() {
                stack.push((c, false));
            }
        }
        out
    }

    /// Parent of every node (`None` for the root and for unreachable nodes).
    pub fn parents(&self) -> Vec<Option<NodeId>> {
        let mut p = vec![None; self.nodes.len()];
        for (id, node) in self.nodes.iter().enumerate() {
            for c in node.children() {
                p[c] = Some(id);
            }
        }
        p
    }

    /// Depth of every reachable node (root = 0).
    pub fn depths(&self) -> Vec<usize> {
        let mut d = vec![0; self.nodes.len()];
        let mut stack = vec![self.root];
        while let Some(id) = stack.pop() {
            for c in self.nodes[id].children() {
                d[c] = d[id] + 1;
                stack.push(c);
            }
        }
        d
    }

    /// Number of levels (a single leaf has depth 1).
    pub fn depth(&self) -> usize {
        self.depths().into_iter().max().unwrap_or(0) + 1
    }

    /// Parts of the leaves under `id`, left to right (symmetry copies not included).
    pub fn leaf_parts(&self, id: NodeId) -> Vec<usize> {
        let mut out = Vec::new();
        let mut stack = vec![id];
        while let Some(n) = stack.pop() {
            match &self.nodes[n] {
                Node::Leaf { part } => out.push(*part),
                Node::Adj { left, right } => {
                    stack.push(*right);
                    stack.push(*left);
                }
                Node::Sym { child, .. } => stack.push(*child),
            }
        }
        out
    }

    /// Every part under `id`, leaves and symmetry copies, in a fixed order that explicit copies
    /// are indexed by: depth first, left before right, and at a symmetry node the parts of its
    /// generator followed by its `copies` as stored (all of instance 1, then instance 2, ...).
    /// So `sym(sym(leaf a, [b]), [c, d])` lists `[a, b, c, d]`.
    pub fn all_parts(&self, id: NodeId) -> Vec<usize> {
        enum Step {
            Visit(NodeId),
            Copies(NodeId),
        }
        let mut out = Vec::new();
        let mut stack = vec![Step::Visit(id)];
        while let Some(step) = stack.pop() {
            match step {
                Step::Copies(n) => {
                    if let Node::Sym { copies, .. } = &self.nodes[n] {
                        out.extend_from_slice(copies);
                    }
                }
                Step::Visit(n) => match &self.nodes[n] {
                    Node::Leaf { part } => out.push(*part),
                    Node::Adj { left, right } => {
                        stack.push(Step::Visit(*right));
                        stack.push(Step::Visit(*left));
                    }
                    Node::Sym { child, .. } => {
                        stack.push(Step::Copies(n));
                        stack.push(Step::Visit(*child));
                    }
                },
            }
        }
        out
    }

    /// The explicit instances of symmetry node `id`: `(k, generator part, copy part)` for every
    /// instance `k >= 1` of every generator part, in `copies` order (empty for a node that is
    /// not a symmetry node or implies its instances).
    pub fn sym_instances(&self, id: NodeId) -> Vec<(u32, usize, usize)> {
        let Node::Sym { child, copies, .. } = &self.nodes[id] else {
            return Vec::new();
        };
        if copies.is_empty() {
            return Vec::new();
        }
        let gen = self.all_parts(*child);
        copies
            .iter()
            .enumerate()
            .map(|(i, &c)| ((i / gen.len()) as u32 + 1, gen[i % gen.len()], c))
            .collect()
    }

    /// Reachable node count by type: (leaves, adjacency, symmetry).
    pub fn type_counts(&self) -> (usize, usize, usize) {
        let mut c = (0, 0, 0);
        for id in self.post_order() {
            match self.nodes[id] {
                Node::Leaf { .. } => c.0 += 1,
                Node::Adj { .. } => c.1 += 1,
                Node::Sym { .. } => c.2 += 1,
            }
        }
        c
    }

    /// The same tree with unreachable nodes dropped and ids renumbered in post-order
    /// (so children always come before parents and the root is last).
    pub fn compacted(&self) -> Hierarchy {
        let order = self.post_order();
        let mut map = vec![usize::MAX; self.nodes.len()];
        for (new, &old) in order.iter().enumerate() {
            map[old] = new;
        }
        let nodes = order
            .iter()
            .map(|&old| match &self.nodes[old] {
                Node::Leaf { part } => Node::Leaf { part: *part },
                Node::Adj { left, right } => Node::Adj {
                    left: map[*left],
                    right: map[*right],
                },
                Node::Sym {
                    child,
                    symmetry,
                    copies,
                } => Node::Sym {
                    child: map[*child],
                    symmetry: *symmetry,
                    copies: copies.clone(),
                },
            })
            .collect::<Vec<_>>();
        Hierarchy {
            root: nodes.len() - 1,
            nodes,
        }
    }

    /// Renames parts through `map` (old part index -> new index).
    pub fn remap_parts(&mut self, map: impl Fn(usize) -> usize) {
        for node in &mut self.nodes {
            match node {
                Node::Leaf { part } => *part = map(*part),
                Node::Sym { copies, .. } => copies.iter_mut().for_each(|p| *p = map(*p)),
                Node::Adj { .. } => {}
            }
        }
    }

    /// Copies the subtree under `id` into `out` (children first), renaming parts through
    /// `part_map`; returns the id of its root in `out`.
    pub fn graft_into(&self, id: NodeId, out: &mut Hierarchy, part_map: &dyn Fn(usize) -> usize) -> NodeId {
        let node = match &self.nodes[id] {
            Node::Leaf { part } => Node::Leaf {
                part: part_map(*part),
            },
            Node::Adj { left, right } => {
                let l = self.graft_into(*left, out, part_map);
                let r = self.graft_into(*right, out, part_map);
                Node::Adj { left: l, right: r }
            }
            Node::Sym {
                child,
                symmetry,
                copies,
            } => {
                let c = self.graft_into(*child, out, part_map);
                Node::Sym {
                    child: c,
                    symmetry: *symmetry,
                    copies: copies.iter().map(|&p| part_map(p)).collect(),
                }
            }
        };
        out.push(node)
    }

    /// Translates the symmetry group of every symmetry node whose parts ([`Hierarchy::all_parts`])
    /// all satisfy `moved`: the groups that move with those parts' boxes (the caller moves the
    /// boxes).
    pub fn translate_groups(&mut self, moved: &dyn Fn(usize) -> bool, shift: &crate::geom::Vec3) {
        self.transform_groups(moved, &nalgebra::Matrix3::identity(), shift);
    }

    /// Maps the symmetry groups whose parts are all `moved` by `x -> linear * x + shift` (as
    /// [`crate::geom::Symmetry::transformed`] does).
    pub fn transform_groups(
        &mut self,
        moved: &dyn Fn(usize) -> bool,
        linear: &nalgebra::Matrix3<f64>,
        shift: &crate::geom::Vec3,
    ) {
        let whole: Vec<bool> = (0..self.nodes.len())
            .map(|id| matches!(self.nodes[id], Node::Sym { .. }) && self.all_parts(id).into_iter().all(moved))
            .collect();
        for (node, whole) in self.nodes.iter_mut().zip(whole) {
            if let (Node::Sym { symmetry, .. }, true) = (node, whole) {
                *symmetry = symmetry.transformed(linear, shift);
            }
        }
    }

    /// Whether a symmetry group with explicit copies lies strictly above `id` (`parents` from
    /// [`Hierarchy::parents`]): editing parts there would change the group's generator, which
    /// its copies must match.
    pub fn under_explicit_copies(&self, parents: &[Option<NodeId>], id: NodeId) -> bool {
        let mut up = parents[id];
        while let Some(p) = up {
            if matches!(&self.nodes[p], Node::Sym { copies, .. } if !copies.is_empty()) {
                return true;
            }
            up = parents[p];
        }
        false
    }

    /// Joins two hierarchies under a new adjacency root; parts of `right` are offset by
    /// `right_part_offset`.
    pub fn join(left: &Hierarchy, right: &Hierarchy, right_part_offset: usize) -> Hierarchy {
        let mut nodes = left.nodes.clone();
        let base = nodes.len();
        let mut r = right.clone();
        r.remap_parts(|p| p + right_part_offset);
        for node in r.nodes {
            nodes.push(match node {
                Node::Adj { left, right } => Node::Adj {
                    left: left + base,
                    right: right + base,
                },
                Node::Sym {
                    child,
                    symmetry,
                    copies,
                } => Node::Sym {
                    child: child + base,
                    symmetry,
                    copies,
                },
                leaf => leaf,
            });
        }
        let root = nodes.len();
        nodes.push(Node::Adj {
            left: left.root,
            right: right.root + base,
        });
        Hierarchy { root, nodes }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geom::Vec3;

    fn reflect() -> Symmetry {
        Symmetry::Reflect {
            normal: Vec3::x(),
            point: Vec3::zeros(),
        }
    }

    /// adj(adj(leaf0, leaf1), sym(leaf2, copies [3]))
    fn sample() -> Hierarchy {
        Hierarchy {
            root: 5,
            nodes: vec![
                Node::Leaf { part: 0 },
                Node::Leaf { part: 1 },
                Node::Adj { left: 0, right: 1 },
                Node::Leaf { part: 2 },
                Node::Sym {
                    child: 3,
                    symmetry: reflect(),
                    copies: vec![3],
                },
                Node::Adj { left: 2, right: 4 },
            ],
        }
    }

    #[test]
    fn valid_tree_passes_and_reports_shape() {
        let h = sample();
        h.validate(4).unwrap();
        assert_eq!(h.depth(), 3);
        assert_eq!(h.type_counts(), (3, 2, 1));
        assert_eq!(h.leaf_parts(h.root), vec![0, 1, 2]);
        let mut all = h.all_parts(h.root);
        all.sort();
        assert_eq!(all, vec![0, 1, 2, 3]);
        assert_eq!(h.post_order(), vec![0, 1, 2, 3, 4, 5]);
    }

    #[test]
    fn invariant_violations_are_named() {
        let h = sample();
        assert!(h
            .validate(5)
            .unwrap_err()
            .to_string()
            .contains("part 4 is not covered"));
        assert!(h.validate(3).unwrap_err().to_string().contains("does not exist"));
        let mut twice = sample();
        twice.nodes[1] = Node::Leaf { part: 0 };
        assert!(twice
            .validate(4)
            .unwrap_err()
            .to_string()
            .contains("already covered"));
        let mut dag = sample();
        dag.nodes[5] = Node::Adj { left: 2, right: 2 };
        assert!(dag.validate(4).is_err());
        let mut cyc = sample();
        cyc.nodes[2] = Node::Adj { left: 0, right: 5 };
        assert!(cyc.validate(4).unwrap_err().to_string().contains("twice"));
        let mut dangling = sample();
        dangling.nodes[5] = Node::Adj { left: 2, right: 9 };
        assert!(dangling.validate(4).unwrap_err().to_string().contains("child 9"));
        let mut orphan = sample();
        orphan.nodes.push(Node::Leaf { part: 0 });
        assert!(orphan
            .validate(4)
            .unwrap_err()
            .to_string()
            .contains("not reachable"));
        let mut copies = sample();
        copies.nodes[4] = Node::Sym {
            child: 3,
            symmetry: reflect(),
            copies: vec![3, 1],
        };
        assert!(copies.validate(4).unwrap_err().to_string().contains("copies"));
    }

    /// adj(leaf 0, sym_z(sym_x(leaf 1, [2]), [3, 4])): four legs under one node.
    fn nested() -> Hierarchy {
        let rz = Symmetry::Reflect {
            normal: Vec3::z(),
            point: Vec3::zeros(),
        };
        Hierarchy {
            root: 4,
            nodes: vec![
                Node::Leaf { part: 1 },
                Node::Sym {
                    child: 0,
                    symmetry: reflect(),
                    copies: vec![2],
                },
                Node::Sym {
                    child: 1,
                    symmetry: rz,
                    copies: vec![3, 4],
                },
                Node::Leaf { part: 0 },
                Node::Adj { left: 3, right: 2 },
            ],
        }
    }

    #[test]
    fn nested_copies_validate_and_list_in_order() {
        let h = nested();
        h.validate(5).unwrap();
        assert_eq!(h.all_parts(h.root), vec![0, 1, 2, 3, 4]);
        assert_eq!(h.all_parts(2), vec![1, 2, 3, 4]);
        assert_eq!(h.leaf_parts(h.root), vec![0, 1]);
        assert_eq!(h.sym_instances(2), vec![(1, 1, 3), (1, 2, 4)]);
        assert_eq!(h.sym_instances(1), vec![(1, 1, 2)]);
        assert!(h.sym_instances(0).is_empty());
        // A translation of three over the pair: copies of instance 1, then of instance 2.
        let mut t = nested();
        t.nodes[2] = Node::Sym {
            child: 1,
            symmetry: Symmetry::Translate {
                displacement: Vec3::z(),
                count: 3,
            },
            copies: vec![3, 4, 5, 6],
        };
        t.validate(7).unwrap();
        assert_eq!(
            t.sym_instances(2),
            vec![(1, 1, 3), (1, 2, 4), (2, 1, 5), (2, 2, 6)]
        );
        // Leaf generators are the one-part case.
        assert_eq!(sample().sym_instances(4), vec![(1, 2, 3)]);
    }

    #[test]
    fn nested_copy_errors_are_named() {
        let err = |h: &Hierarchy, parts: usize| h.validate(parts).unwrap_err().to_string();
        let mut short = nested();
        short.nodes[2] = Node::Sym {
            child: 1,
            symmetry: Symmetry::Reflect {
                normal: Vec3::z(),
                point: Vec3::zeros(),
            },
            copies: vec![3],
        };
        let e = err(&short, 4);
        assert!(
            e.contains("hierarchy node 2") && e.contains("generator of 2 part(s)"),
            "{e}"
        );
        assert!(e.contains("= 2"), "{e}");
        // An inner group with implied instances under explicit copies.
        let mut implied = nested();
        implied.nodes[1] = Node::Sym {
            child: 0,
            symmetry: reflect(),
            copies: vec![],
        };
        implied.nodes[2] = Node::Sym {
            child: 1,
            symmetry: Symmetry::Reflect {
                normal: Vec3::z(),
                point: Vec3::zeros(),
            },
            copies: vec![3],
        };
        let e = err(&implied, 4);
        assert!(e.contains("node 1") && e.contains("implied instances"), "{e}");
        // ...while implied instances over explicit copies are fine (GRASS-style nesting).
        let mut outer_implied = nested();
        outer_implied.nodes[2] = Node::Sym {
            child: 1,
            symmetry: reflect(),
            copies: vec![],
        };
        outer_implied.validate(3).unwrap();
        // A copy that is also a leaf.
        let mut twice = nested();
        twice.nodes[2] = Node::Sym {
            child: 1,
            symmetry: reflect(),
            copies: vec![3, 1],
        };
        assert!(err(&twice, 4).contains("part 1 is already covered"));
    }

    #[test]
    fn compaction_and_join_keep_structure() {
        let mut h = sample();
        h.nodes.swap(0, 5);
        h.root = 0;
        h.nodes[0] = Node::Adj { left: 2, right: 4 };
        h.nodes[2] = Node::Adj { left: 5, right: 1 };
        h.nodes[5] = Node::Leaf { part: 0 };
        h.validate(4).unwrap();
        let c = h.compacted();
        c.validate(4).unwrap();
        assert_eq!(c.root, c.nodes.len() - 1);
        assert_eq!(c.leaf_parts(c.root), h.leaf_parts(h.root));

        let j = Hierarchy::join(&sample(), &Hierarchy::leaf(0), 4);
        j.validate(5).unwrap();
        assert_eq!(j.leaf_parts(j.root), vec![0, 1, 2, 4]);
        assert_eq!(j.depth(), 4);
    }
}
