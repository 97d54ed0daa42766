//! A shape: parts (boxes with optional mesh, label and provenance) and their hierarchy.

use super::hierarchy::{Hierarchy, Node, NodeId};
use crate::error::{Error, Result};
use crate::geom::obb::bounds_of;
use crate::geom::{Obb, Vec3};
use nalgebra::{Matrix3, Matrix4};
use serde::{Deserialize, Serialize};

/// Where a part came from.
#[derive(Debug, Clone, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Provenance {
    /// Id of the source shape.
    pub shape: String,
    /// Index of the part in the source shape.
    pub part: usize,
}

/// One part of a shape: its box and what else is known about it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Part {
    /// The part's oriented box, in shape units.
    pub obb: Obb,
    /// Free-form name (e.g. `leg`, an OBJ group name); `None` when there is none.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub label: Option<String>,
    /// Path of the part's mesh file (OBJ), relative to the shape file's folder.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mesh: Option<String>,
    /// The source part this one was taken from; `None` for original or synthesized parts.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub provenance: Option<Provenance>,
}

impl Part {
    /// A bare part: the box only, with no label, mesh or provenance.
    pub fn from_obb(obb: Obb) -> Self {
        Part {
            obb,
            label: None,
            mesh: None,
            provenance: None,
        }
    }
}

/// A shape: its parts and, optionally, a binary hierarchy over them. See
/// [`Shape::validate`] for the invariants.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Shape {
    /// Name of the shape, used in provenance, captions and error messages.
    pub id: String,
    /// Object class such as `chair`; `None` when unknown.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub category: Option<String>,
    /// The parts, at most [`MAX_PARTS`]; indices into this are the part numbers used elsewhere.
    pub parts: Vec<Part>,
    /// Hierarchy over the parts; `None` means a flat shape with no symmetry instances.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub hierarchy: Option<Hierarchy>,
}

/// One box of the shape with symmetries applied: `part` is the part it comes from and
/// `instance` which copy of it (0 = the part's own box).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlacedBox {
    /// The box where this copy sits.
    pub obb: Obb,
    /// Index of the part in [`Shape::parts`].
    pub part: usize,
    /// Copy number, 0 for the part's own box; nested groups multiply the numbers.
    pub instance: u32,
}

impl From<Instance> for PlacedBox {
    fn from(i: Instance) -> Self {
        PlacedBox {
            obb: i.obb,
            part: i.part,
            instance: i.instance,
        }
    }
}

/// A part's mesh path must stay inside the shape file's folder: relative, without `..`, and
/// naming an OBJ file (so no file elsewhere on the system is read through a shape file).
pub fn check_mesh_path(mesh: &str) -> std::result::Result<(), &'static str> {
    use std::path::Component;
    let path = std::path::Path::new(mesh);
    if mesh.is_empty() || mesh.contains('\\') {
        return Err("must be a relative path with '/' separators");
    }
    if !path
        .components()
        .all(|c| matches!(c, Component::Normal(_) | Component::CurDir))
    {
        return Err("must stay inside the shape file's folder (relative, no '..')");
    }
    if !path.extension().is_some_and(|e| e.eq_ignore_ascii_case("obj")) {
        return Err("must name an .obj file");
    }
    Ok(())
}

/// Most parts a shape may have (real shapes have tens; composition stays interactive up to
/// about a thousand).
pub const MAX_PARTS: usize = 20_000;

/// One placed copy of a part: the part's own box (`instance == 0`) or an implied symmetry copy,
/// with the map taking the part's own geometry to this copy: `x -> linear * x + offset`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Instance {
    /// Index of the part in [`Shape::parts`].
    pub part: usize,
    /// Copy number, 0 for the part's own box (as in [`PlacedBox::instance`]).
    pub instance: u32,
    /// The box of this copy.
    pub obb: Obb,
    /// Orthogonal linear part of the map; a reflection when its determinant is negative.
    pub linear: Matrix3<f64>,
    /// Translation part of the map, in shape units.
    pub offset: Vec3,
}

impl Instance {
    /// Whether this copy is implied by a symmetry group rather than being the part itself.
    pub fn implied(&self) -> bool {
        self.instance > 0
    }

    /// The placement as a homogeneous matrix.
    pub fn transform(&self) -> Matrix4<f64> {
        let mut t = self.linear.to_homogeneous();
        t.fixed_view_mut::<3, 1>(0, 3).copy_from(&self.offset);
        t
    }
}

/// Every instance under `id`, children before parents by an explicit post-order walk (no
/// recursion: depth comes from user files).
fn instances_under(h: &Hierarchy, id: NodeId, own: &dyn Fn(usize) -> Instance) -> Vec<Instance> {
    let mut order = Vec::new();
    let mut stack = vec![(id, false)];
    while let Some((n, expanded)) = stack.pop() {
        if expanded {
            order.push(n);
        } else {
            stack.push((n, true));
            stack.extend(h.nodes[n].children().map(|c| (c, false)));
        }
    }
    let mut under: Vec<Option<Vec<Instance>>> = vec![None; h.nodes.len()];
    for n in order {
        let v = match &h.nodes[n] {
            Node::Leaf { part } => vec![own(*part)],
            Node::Adj { left, right } => {
                let mut v = under[*left].take().unwrap_or_default();
                v.extend(under[*right].take().unwrap_or_default());
                v
            }
            Node::Sym {
                child,
                symmetry,
                copies,
            } => {
                let gen = under[*child].take().unwrap_or_default();
                if !copies.is_empty() {
                    let mut v = gen;
                    v.extend(copies.iter().map(|&p| own(p)));
                    v
                } else {
                    let count = symmetry.count();
                    let mut v = Vec::with_capacity(gen.len() * count as usize);
                    for k in 0..count {
                        let (m, t) = symmetry.instance_map(k);
                        v.extend(gen.iter().map(|g| Instance {
                            part: g.part,
                            // Nested groups multiply instance numbers.
                            instance: g.instance * count + k,
                            obb: symmetry.apply(&g.obb, k),
                            linear: m * g.linear,
                            offset: m * g.offset + t,
                        }));
                    }
                    v
                }
            }
        };
        under[n] = Some(v);
    }
    under[id].take().unwrap_or_default()
}

/// Turns every implied symmetry instance under `h` into a box of its own (appended to `boxes`)
/// realised as an explicit copy, inner groups first so an outer group copies the inner copies
/// too (copy order as [`Hierarchy::all_parts`] defines it). Returns the new hierarchy and, for
/// every appended box, the box it is an instance of.
pub fn make_instances_explicit(h: &Hierarchy, boxes: &mut Vec<Obb>) -> (Hierarchy, Vec<usize>) {
    let mut sh = h.clone();
    let first_new = boxes.len();
    let mut origin = Vec::new();
    for id in sh.post_order() {
        if let Node::Sym {
            child,
            symmetry,
            copies,
        } = &sh.nodes[id]
        {
            if copies.is_empty() {
                let (c, s) = (*child, *symmetry);
                let gen = sh.all_parts(c);
                let mut new_copies = Vec::with_capacity(gen.len() * (s.count() as usize).saturating_sub(1));
                for k in 1..s.count() {
                    for &g in &gen {
                        boxes.push(s.apply(&boxes[g], k));
                        let root = if g >= first_new { origin[g - first_new] } else { g };
                        origin.push(root);
                        new_copies.push(boxes.len() - 1);
                    }
                }
                sh.nodes[id] = Node::Sym {
                    child: c,
                    symmetry: s,
                    copies: new_copies,
                };
            }
        }
    }
    (sh, origin)
}

impl Shape {
    /// Puts every explicit symmetry copy where its group maps its generator (after the
    /// generators' boxes changed), inner groups first. No hierarchy: nothing to do.
    pub fn sync_explicit_copies(&mut self) {
        let Some(h) = self.hierarchy.as_ref() else {
            return;
        };
        for id in h.post_order() {
            if let crate::structure::Node::Sym { symmetry, .. } = &h.nodes[id] {
                for (k, gen, c) in h.sym_instances(id) {
                    self.parts[c].obb = symmetry.apply(&self.parts[gen].obb, k);
                }
            }
        }
    }

    /// A shape without a category; nothing is checked (see [`Shape::validate`]).
    pub fn new(id: impl Into<String>, parts: Vec<Part>, hierarchy: Option<Hierarchy>) -> Self {
        Shape {
            id: id.into(),
            category: None,
            parts,
            hierarchy,
        }
    }

    /// Checks the shape's invariants: at least one part and a hierarchy (when present) that
    /// covers every part exactly once.
    pub fn validate(&self) -> Result<()> {
        if self.parts.is_empty() {
            return Err(Error::invalid(format!("shape {}", self.id), "has no parts"));
        }
        if self.parts.len() > MAX_PARTS {
            return Err(Error::invalid(
                format!("shape {}", self.id),
                format!(
                    "has {} parts; at most {MAX_PARTS} are supported",
                    self.parts.len()
                ),
            ));
        }
        for (i, p) in self.parts.iter().enumerate() {
            let o = &p.obb;
            let numbers = o.center.iter().chain(o.lengths.iter());
            if !numbers.clone().all(|v| v.is_finite())
                || !numbers
                    .clone()
                    .all(|v| v.abs() <= crate::geom::obb::MAX_COORDINATE)
            {
                return Err(Error::invalid(
                    format!("shape {} part {i}", self.id),
                    format!(
                        "box centre or lengths are not finite numbers of at most {:e}",
                        crate::geom::obb::MAX_COORDINATE
                    ),
                ));
            }
            if let Some(m) = &p.mesh {
                check_mesh_path(m).map_err(|msg| Error::invalid(format!("part {i} mesh {m:?}"), msg))?;
            }
        }
        if let Some(h) = &self.hierarchy {
            h.validate(self.parts.len())?;
        }
        Ok(())
    }

    /// The parts' own boxes, in part order, without symmetry instances.
    pub fn boxes(&self) -> Vec<Obb> {
        self.parts.iter().map(|p| p.obb).collect()
    }

    /// Every box of the shape with implied symmetry instances generated, in
    /// [`Hierarchy::all_parts`] order for the parts. Parts realised as explicit symmetry copies
    /// (at any depth) appear once, as themselves, with instance 0. Nested implied groups compose.
    pub fn placed_boxes(&self) -> Vec<PlacedBox> {
        self.instances().into_iter().map(PlacedBox::from).collect()
    }

    /// [`Shape::placed_boxes`] of the substructure under node `id` of the shape's hierarchy
    /// (empty without one).
    pub fn placed_boxes_under(&self, id: NodeId) -> Vec<PlacedBox> {
        match &self.hierarchy {
            Some(h) if id < h.nodes.len() => instances_under(h, id, &|p| self.own_instance(p))
                .into_iter()
                .map(PlacedBox::from)
                .collect(),
            _ => Vec::new(),
        }
    }

    /// Part `part` as itself: instance 0, the identity map.
    fn own_instance(&self, part: usize) -> Instance {
        Instance {
            part,
            instance: 0,
            obb: self.parts[part].obb,
            linear: Matrix3::identity(),
            offset: Vec3::zeros(),
        }
    }

    /// [`Shape::placed_boxes`] with the exact symmetry map of each copy (what meshes need:
    /// unlike the box-to-box map, it keeps mirror copies mirrored).
    pub fn instances(&self) -> Vec<Instance> {
        let own = |part: usize| self.own_instance(part);
        match &self.hierarchy {
            None => (0..self.parts.len()).map(own).collect(),
            Some(h) => instances_under(h, h.root, &own),
        }
    }

    /// The same shape with every implied symmetry instance made a part of its own (a copy of
    /// its generator part, without provenance), so that single instances can be removed or
    /// moved; and for every part of the new shape the original part it comes from.
    pub fn with_explicit_instances(&self) -> (Shape, Vec<usize>) {
        let mut from: Vec<usize> = (0..self.parts.len()).collect();
        let Some(h) = &self.hierarchy else {
            return (self.clone(), from);
        };
        let mut boxes = self.boxes();
        let (h, origin) = make_instances_explicit(h, &mut boxes);
        let mut parts = self.parts.clone();
        for (k, &g) in origin.iter().enumerate() {
            let mut p = self.parts[g].clone();
            p.obb = boxes[self.parts.len() + k];
            p.provenance = None;
            parts.push(p);
        }
        from.extend(origin);
        let shape = Shape {
            id: self.id.clone(),
            category: self.category.clone(),
            parts,
            hierarchy: Some(h),
        };
        (shape, from)
    }

    /// Axis-aligned bounds of all placed boxes.
    pub fn bounds(&self) -> (Vec3, Vec3) {
        let placed: Vec<Obb> = self.placed_boxes().iter().map(|b| b.obb).collect();
        bounds_of(&placed).unwrap_or((Vec3::zeros(), Vec3::zeros()))
    }

    /// Diagonal of the axis-aligned bounds of all placed boxes: the shape's scale.
    pub fn diagonal(&self) -> f64 {
        let (lo, hi) = self.bounds();
        (hi - lo).norm()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geom::Symmetry;

    #[test]
    fn explicit_nested_copies_appear_as_themselves() {
        // Four real legs: sym_z(sym_x(leg 1, [2]), [3, 4]) beside the seat 0; an implied
        // reflection in y over the whole thing doubles every box.
        let leg = |x: f64, z: f64| {
            Part::from_obb(Obb::axis_aligned(
                Vec3::new(x, -0.3, z),
                Vec3::new(0.05, 0.4, 0.06),
            ))
        };
        let seat = Part::from_obb(Obb::axis_aligned(Vec3::zeros(), Vec3::new(1.0, 0.1, 1.0)));
        let parts = vec![
            seat,
            leg(0.4, 0.3),
            leg(-0.4, 0.3),
            leg(0.4, -0.3),
            leg(-0.4, -0.3),
        ];
        let refl = |n: Vec3| Symmetry::Reflect {
            normal: n,
            point: Vec3::zeros(),
        };
        let mut h = Hierarchy {
            root: 4,
            nodes: vec![
                Node::Leaf { part: 1 },
                Node::Sym {
                    child: 0,
                    symmetry: refl(Vec3::x()),
                    copies: vec![2],
                },
                Node::Sym {
                    child: 1,
                    symmetry: refl(Vec3::z()),
                    copies: vec![3, 4],
                },
                Node::Leaf { part: 0 },
                Node::Adj { left: 3, right: 2 },
            ],
        };
        let s = Shape::new("t", parts.clone(), Some(h.clone()));
        s.validate().unwrap();
        let placed = s.placed_boxes();
        assert_eq!(
            placed.iter().map(|b| b.part).collect::<Vec<_>>(),
            vec![0, 1, 2, 3, 4]
        );
        for b in &placed {
            assert_eq!((b.obb, b.instance), (parts[b.part].obb, 0));
        }
        h.nodes.push(Node::Sym {
            child: 4,
            symmetry: refl(Vec3::y()),
            copies: vec![],
        });
        h.root = 5;
        let s = Shape::new("t", parts, Some(h));
        s.validate().unwrap();
        let placed = s.placed_boxes();
        assert_eq!(placed.len(), 10);
        assert_eq!(placed[5].part, 0);
        assert_eq!(placed[6].instance, 1);
        assert!((placed[6].obb.center - Vec3::new(0.4, 0.3, 0.3)).norm() < 1e-12);
    }

    #[test]
    fn placed_boxes_expand_nested_symmetry() {
        // Four legs: a leg reflected in x, then the pair reflected in z.
        let leg = Obb::axis_aligned(Vec3::new(0.4, -0.3, 0.3), Vec3::new(0.05, 0.4, 0.05));
        let seat = Obb::axis_aligned(Vec3::zeros(), Vec3::new(1.0, 0.1, 1.0));
        let rx = Symmetry::Reflect {
            normal: Vec3::x(),
            point: Vec3::zeros(),
        };
        let rz = Symmetry::Reflect {
            normal: Vec3::z(),
            point: Vec3::zeros(),
        };
        let h = Hierarchy {
            root: 4,
            nodes: vec![
                Node::Leaf { part: 0 },
                Node::Sym {
                    child: 0,
                    symmetry: rx,
                    copies: vec![],
                },
                Node::Sym {
                    child: 1,
                    symmetry: rz,
                    copies: vec![],
                },
                Node::Leaf { part: 1 },
                Node::Adj { left: 2, right: 3 },
            ],
        };
        let s = Shape::new("t", vec![Part::from_obb(leg), Part::from_obb(seat)], Some(h));
        s.validate().unwrap();
        let placed = s.placed_boxes();
        assert_eq!(placed.len(), 5);
        let mut corners: Vec<(i32, i32)> = placed
            .iter()
            .filter(|b| b.part == 0)
            .map(|b| {
                (
                    (b.obb.center.x * 10.0).round() as i32,
                    (b.obb.center.z * 10.0).round() as i32,
                )
            })
            .collect();
        corners.sort();
        assert_eq!(corners, vec![(-4, -3), (-4, 3), (4, -3), (4, 3)]);
        assert!((s.diagonal() - (2.0f64 + 0.55 * 0.55).sqrt()).abs() < 1e-9);
    }
}
