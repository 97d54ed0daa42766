//! A short description of a shape (what `scores info` prints).

use super::{Node, Shape};
use serde::Serialize;

/// One symmetry node of a shape's hierarchy, as [`Summary`] lists it.
#[derive(Debug, Clone, Serialize)]
pub struct SymmetrySummary {
    /// Hierarchy node id of the group.
    pub node: usize,
    /// `reflect`, `rotate` or `translate` (the group's JSON `type` tag).
    pub kind: &'static str,
    /// Instances including the generator.
    pub count: u32,
    /// Parts of the generator in [`super::Hierarchy::all_parts`] order (nested copies included), the
    /// order `copies` is indexed by.
    pub generator_parts: Vec<usize>,
    /// Parts realising the other instances, when explicit.
    pub copies: Vec<usize>,
}

/// Counts, hierarchy statistics and bounds of one shape; also serialised as JSON.
#[derive(Debug, Clone, Serialize)]
pub struct Summary {
    /// The shape's id.
    pub id: String,
    /// The shape's category, `None` when unknown.
    pub category: Option<String>,
    /// Number of parts (symmetry instances not counted).
    pub parts: usize,
    /// Boxes with every symmetry instance placed.
    pub placed_boxes: usize,
    /// Parts that name a mesh file.
    pub parts_with_mesh: usize,
    /// Whether the shape has a hierarchy; the hierarchy counts below are 0 when it has none.
    pub has_hierarchy: bool,
    /// Number of levels of the hierarchy (a single leaf has depth 1).
    pub hierarchy_depth: usize,
    /// Number of adjacency nodes in the hierarchy.
    pub adjacency_nodes: usize,
    /// Number of symmetry nodes in the hierarchy.
    pub symmetry_nodes: usize,
    /// Every symmetry node, children before parents; empty without a hierarchy.
    pub symmetry_groups: Vec<SymmetrySummary>,
    /// Low corner of the axis-aligned bounds of all placed boxes.
    pub bounds_min: [f64; 3],
    /// High corner of the axis-aligned bounds of all placed boxes.
    pub bounds_max: [f64; 3],
    /// Length of the bounds' diagonal: the shape's scale.
    pub diagonal: f64,
    /// GRASS 12-parameter vector of every part, in part order.
    pub boxes: Vec<[f64; 12]>,
}

impl Summary {
    /// Counts and measures a shape, placing its symmetry instances; expects a valid shape
    /// ([`Shape::validate`]).
    pub fn of(shape: &Shape) -> Summary {
        let (lo, hi) = shape.bounds();
        let mut s = Summary {
            id: shape.id.clone(),
            category: shape.category.clone(),
            parts: shape.parts.len(),
            placed_boxes: shape.placed_boxes().len(),
            parts_with_mesh: shape.parts.iter().filter(|p| p.mesh.is_some()).count(),
            has_hierarchy: shape.hierarchy.is_some(),
            hierarchy_depth: 0,
            adjacency_nodes: 0,
            symmetry_nodes: 0,
            symmetry_groups: vec![],
            bounds_min: lo.into(),
            bounds_max: hi.into(),
            diagonal: (hi - lo).norm(),
            boxes: shape.parts.iter().map(|p| p.obb.to_params()).collect(),
        };
        if let Some(h) = &shape.hierarchy {
            let (_, adj, sym) = h.type_counts();
            s.hierarchy_depth = h.depth();
            s.adjacency_nodes = adj;
            s.symmetry_nodes = sym;
            for id in h.post_order() {
                if let Node::Sym {
                    child,
                    symmetry,
                    copies,
                } = &h.nodes[id]
                {
                    s.symmetry_groups.push(SymmetrySummary {
                        node: id,
                        kind: symmetry.kind_name(),
                        count: symmetry.count(),
                        generator_parts: h.all_parts(*child),
                        copies: copies.clone(),
                    });
                }
            }
        }
        s
    }

    /// Human-readable text.
    pub fn to_text(&self) -> String {
        use std::fmt::Write;
        let mut t = String::new();
        let _ = writeln!(t, "shape       {}", self.id);
        if let Some(c) = &self.category {
            let _ = writeln!(t, "category    {c}");
        }
        let _ = writeln!(
            t,
            "parts       {} ({} boxes with symmetry instances, {} with mesh)",
            self.parts, self.placed_boxes, self.parts_with_mesh
        );
        if self.has_hierarchy {
            let _ = writeln!(
                t,
                "hierarchy   depth {}, {} adjacency and {} symmetry nodes",
                self.hierarchy_depth, self.adjacency_nodes, self.symmetry_nodes
            );
        } else {
            let _ = writeln!(t, "hierarchy   none");
        }
        for g in &self.symmetry_groups {
            let _ = writeln!(
                t,
                "  symmetry  node {}: {} x{} of parts {:?}{}",
                g.node,
                g.kind,
                g.count,
                g.generator_parts,
                if g.copies.is_empty() {
                    String::new()
                } else {
                    format!(", copies {:?}", g.copies)
                }
            );
        }
        let _ = writeln!(
            t,
            "bounds      [{:.4}, {:.4}, {:.4}] .. [{:.4}, {:.4}, {:.4}]",
            self.bounds_min[0],
            self.bounds_min[1],
            self.bounds_min[2],
            self.bounds_max[0],
            self.bounds_max[1],
            self.bounds_max[2]
        );
        let _ = writeln!(t, "diagonal    {:.6}", self.diagonal);
        t
    }
}
