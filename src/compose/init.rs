//! The starting point of a composition: parts chosen from several sources, placed by centroid,
//! and an initial hierarchy made of each source's induced subtree joined under a common parent.

use crate::error::{Error, Result};
use crate::geom::{Obb, Vec3};
use crate::structure::builder::{build_hierarchy, BuildOptions};
use crate::structure::{induced_hierarchy, Hierarchy, Node, Part, Provenance, Shape};
use nalgebra::Matrix3;

/// One source of a composition: a shape, the parts taken from it (all when `None`), a rotation
/// and a uniform scale about its centroid, and an extra offset applied after centroid alignment.
#[derive(Debug, Clone)]
pub struct Source<'a> {
    /// The shape the parts come from.
    pub shape: &'a Shape,
    /// Indices into `shape.parts` of the parts taken (`None`: all); [`assemble`] refuses an
    /// empty list, an index out of range or a repeated one.
    pub parts: Option<Vec<usize>>,
    /// Where the source's centroid (the centre of its bounds) goes, after rotation and scaling.
    pub offset: Vec3,
    /// Uniform scale about the centroid (must be positive).
    pub scale: f64,
    /// A rotation (orthogonal, determinant 1) about the centroid.
    pub rotation: Matrix3<f64>,
}

impl<'a> Source<'a> {
    /// All parts, no offset, no scaling.
    pub fn whole(shape: &'a Shape) -> Self {
        Source {
            shape,
            parts: None,
            offset: Vec3::zeros(),
            scale: 1.0,
            rotation: Matrix3::identity(),
        }
    }
}

/// The assembled input: parts of all sources (in source order, then selection order), which
/// source each came from, and the initial hierarchy.
#[derive(Debug, Clone)]
pub struct Assembly {
    /// The chosen parts, placed, with the initial hierarchy; its id joins the sources' ids with
    /// `+`.
    pub shape: Shape,
    /// Index of the source of every part.
    pub source_of: Vec<usize>,
    /// Where chosen parts touched left-out parts of their sources, for attaching the sources
    /// to each other ([`super::attach`]).
    pub attachment: super::attach::Attachment,
}

/// Centre of the axis-aligned bounds of a shape's placed boxes.
fn centroid(shape: &Shape) -> Vec3 {
    let (lo, hi) = shape.bounds();
    (lo + hi) * 0.5
}

/// Puts the chosen parts of every source together: each source's centroid moves to the origin
/// plus its offset; the initial hierarchy joins the sources' induced subtrees (or a hierarchy
/// built from the boxes, for a source without one) under a common parent.
pub fn assemble(sources: &[Source]) -> Result<Assembly> {
    if sources.is_empty() {
        return Err(Error::invalid("composition", "needs at least one source"));
    }
    let mut parts = Vec::new();
    let mut source_of = Vec::new();
    let mut attachment = super::attach::Attachment::default();
    let mut hierarchy: Option<Hierarchy> = None;
    for (si, src) in sources.iter().enumerate() {
        let shape = src.shape;
        let chosen: Vec<usize> = match &src.parts {
            Some(list) => list.clone(),
            None => (0..shape.parts.len()).collect(),
        };
        if chosen.is_empty() {
            return Err(Error::invalid(
                format!("source {} ({})", si + 1, shape.id),
                "no parts chosen",
            ));
        }
        for (k, &p) in chosen.iter().enumerate() {
            if p >= shape.parts.len() {
                return Err(Error::invalid(
                    format!("source {} ({})", si + 1, shape.id),
                    format!(
                        "part {p} does not exist (the shape has {} parts)",
                        shape.parts.len()
                    ),
                ));
            }
            if chosen[..k].contains(&p) {
                return Err(Error::invalid(
                    format!("source {} ({})", si + 1, shape.id),
                    format!("part {p} is chosen twice"),
                ));
            }
        }
        if !(src.scale.is_finite() && src.scale > 0.0) {
            return Err(Error::invalid(
                format!("source {} ({})", si + 1, shape.id),
                format!("scale {} must be positive", src.scale),
            ));
        }
        let r = &src.rotation;
        if !(r.iter().all(|x| x.is_finite())
            && (r.transpose() * r - Matrix3::identity()).amax() < 1e-6
            && (r.determinant() - 1.0).abs() < 1e-6)
        {
            return Err(Error::invalid(
                format!("source {} ({})", si + 1, shape.id),
                "the rotation is not a rotation matrix",
            ));
        }
        // x -> scale * R (x - centroid) + offset
        let c = centroid(shape);
        let linear = r * src.scale;
        let shift = src.offset - linear * c;
        let base = parts.len();
        for &p in &chosen {
            let mut part: Part = shape.parts[p].clone();
            let turned = part.obb.transformed(r, &Vec3::zeros());
            part.obb = Obb {
                center: linear * part.obb.center + shift,
                lengths: part.obb.lengths * src.scale,
                axes: turned.axes,
            };
            part.provenance = Some(Provenance {
                shape: shape.id.clone(),
                part: p,
            });
            attachment
                .source_of
                .insert(part.provenance.clone().expect("set above"), si);
            parts.push(part);
            source_of.push(si);
        }
        attachment.seams.extend(super::attach::source_seams(
            shape,
            &chosen,
            si,
            (r, src.scale, &shift),
            attachment.options.contact_tolerance,
        ));
        let mut sub = match &shape.hierarchy {
            Some(h) => induced_hierarchy(h, &chosen).expect("non-empty selection"),
            None => {
                let boxes: Vec<_> = parts[base..].iter().map(|p| p.obb).collect();
                build_hierarchy(&boxes, &BuildOptions::default())
            }
        };
        // Symmetry groups move with their source.
        for node in &mut sub.nodes {
            if let Node::Sym { symmetry, .. } = node {
                *symmetry = symmetry.transformed(&linear, &shift);
            }
        }
        hierarchy = Some(match hierarchy {
            None => {
                let mut s = sub;
                s.remap_parts(|p| p + base);
                s
            }
            Some(h) => Hierarchy::join(&h, &sub, base).compacted(),
        });
    }
    let mut shape = Shape::new(
        sources
            .iter()
            .map(|s| s.shape.id.as_str())
            .collect::<Vec<_>>()
            .join("+"),
        parts,
        hierarchy,
    );
    shape.category = sources[0].shape.category.clone();
    shape.validate()?;
    Ok(Assembly {
        shape,
        source_of,
        attachment,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geom::{Obb, Symmetry};

    fn boxed(x: f64) -> Part {
        Part::from_obb(Obb::axis_aligned(
            Vec3::new(x, 0.0, 0.0),
            Vec3::new(0.1, 0.1, 0.1),
        ))
    }

    /// adj(adj(0, 1), sym(2 copies [3]))
    fn source() -> Shape {
        let h = Hierarchy {
            root: 5,
            nodes: vec![
                Node::Leaf { part: 0 },
                Node::Leaf { part: 1 },
                Node::Adj { left: 0, right: 1 },
                Node::Leaf { part: 2 },
                Node::Sym {
                    child: 3,
                    symmetry: Symmetry::Reflect {
                        normal: Vec3::x(),
                        point: Vec3::new(2.5, 0.0, 0.0),
                    },
                    copies: vec![3],
                },
                Node::Adj { left: 2, right: 4 },
            ],
        };
        Shape::new("s", (0..4).map(|i| boxed(i as f64)).collect(), Some(h))
    }

    #[test]
    fn induced_subtree_collapses_and_renumbers() {
        let s = source();
        let h = s.hierarchy.as_ref().unwrap();
        let i = induced_hierarchy(h, &[1, 2, 3]).unwrap();
        i.validate(3).unwrap();
        // Part 1 alone stays a leaf; the symmetry group is whole.
        assert_eq!(i.type_counts(), (2, 1, 1));
        let i = induced_hierarchy(h, &[3, 0]).unwrap();
        i.validate(2).unwrap();
        // The group is broken: its kept copy is a plain leaf.
        assert_eq!(i.type_counts(), (2, 1, 0));
        assert_eq!(i.leaf_parts(i.root), vec![1, 0]);
        assert!(induced_hierarchy(h, &[]).is_none());
    }

    /// adj(leaf 0, sym_z(sym_x(leaf 1, [2]), [3, 4])) over five boxes.
    fn nested_source() -> Shape {
        let refl = |n: Vec3| Symmetry::Reflect {
            normal: n,
            point: Vec3::zeros(),
        };
        let h = Hierarchy {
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
        Shape::new("n", (0..5).map(|i| boxed(i as f64)).collect(), Some(h))
    }

    #[test]
    fn induced_subtree_of_nested_copies() {
        let s = nested_source();
        let h = s.hierarchy.as_ref().unwrap();
        // Everything but the seat: the nested group, whole, parts renumbered.
        let i = induced_hierarchy(h, &[4, 3, 2, 1]).unwrap();
        i.validate(4).unwrap();
        assert_eq!(i.type_counts(), (1, 0, 2));
        assert_eq!(i.all_parts(i.root), vec![3, 2, 1, 0]);
        assert_eq!(i.sym_instances(i.root), vec![(1, 3, 1), (1, 2, 0)]);
        // One z-copy dropped: the inner pair stays a group, the other copy a leaf.
        let i = induced_hierarchy(h, &[0, 1, 2, 4]).unwrap();
        i.validate(4).unwrap();
        assert_eq!(i.type_counts(), (3, 2, 1));
        assert_eq!(i.all_parts(i.root), vec![0, 1, 2, 3]);
        let Node::Adj { right, .. } = i.nodes[i.root] else {
            panic!("{i:?}")
        };
        let Node::Adj { left: pair, .. } = i.nodes[right] else {
            panic!("{i:?}")
        };
        assert_eq!(i.sym_instances(pair), vec![(1, 1, 2)]);
        // The inner pair broken too: plain leaves, generator side first.
        let i = induced_hierarchy(h, &[3, 2]).unwrap();
        i.validate(2).unwrap();
        assert_eq!(i.type_counts(), (2, 1, 0));
        assert_eq!(i.leaf_parts(i.root), vec![1, 0]);
        let i = induced_hierarchy(h, &[1, 4]).unwrap();
        assert_eq!((i.type_counts(), i.leaf_parts(i.root)), ((2, 1, 0), vec![0, 1]));
    }

    #[test]
    fn a_broken_group_keeps_its_complete_orbits_grouped() {
        // A mirrored side of three parts (0, 1, 2) with explicit copies (3, 4, 5).
        let mut h = Hierarchy::chain(3);
        let side = h.root;
        let group = h.push(Node::Sym {
            child: side,
            symmetry: Symmetry::Reflect {
                normal: Vec3::z(),
                point: Vec3::zeros(),
            },
            copies: vec![3, 4, 5],
        });
        h.root = group;
        // Part 1 gone: parts 0 and 2 stay a mirrored pair with their copies, 4 joins as a leaf.
        let i = induced_hierarchy(&h, &[0, 2, 3, 4, 5]).unwrap();
        i.validate(5).unwrap();
        let groups: Vec<_> = (0..i.nodes.len()).flat_map(|id| i.sym_instances(id)).collect();
        assert_eq!(groups, vec![(1, 0, 2), (1, 1, 4)]);
        assert_eq!(i.type_counts(), (3, 2, 1));
        assert_eq!(i.leaf_parts(i.root), vec![0, 1, 3]);
        // Nothing complete left: plain leaves.
        let i = induced_hierarchy(&h, &[0, 4]).unwrap();
        assert_eq!(i.type_counts(), (2, 1, 0));
    }

    #[test]
    fn assembly_aligns_centroids_and_joins_hierarchies() {
        let a = source();
        let b = source();
        let asm = assemble(&[
            Source {
                shape: &a,
                parts: Some(vec![0, 1]),
                offset: Vec3::zeros(),
                scale: 1.0,
                rotation: Matrix3::identity(),
            },
            Source {
                shape: &b,
                parts: Some(vec![2, 3]),
                offset: Vec3::new(0.0, 1.0, 0.0),
                scale: 2.0,
                rotation: Matrix3::identity(),
            },
        ])
        .unwrap();
        assert_eq!(asm.shape.parts.len(), 4);
        assert_eq!(asm.source_of, vec![0, 0, 1, 1]);
        // Source centroid is x = 1.5 (boxes 0..3): parts shift by -1.5, then the offset.
        assert!((asm.shape.parts[0].obb.center.x + 1.5).abs() < 1e-12);
        // Source b is also scaled by 2 about its centroid.
        assert!((asm.shape.parts[2].obb.center - Vec3::new(1.0, 1.0, 0.0)).norm() < 1e-12);
        assert!((asm.shape.parts[2].obb.lengths.x - 0.2).abs() < 1e-12);
        let h = asm.shape.hierarchy.as_ref().unwrap();
        assert_eq!(h.type_counts(), (3, 2, 1));
        // The moved symmetry still maps the generator onto its copy.
        let placed = asm.shape.placed_boxes();
        assert_eq!(placed.len(), 4);
        if let Node::Sym { symmetry, .. } = h.nodes.iter().find(|n| matches!(n, Node::Sym { .. })).unwrap() {
            let moved = symmetry.apply(&asm.shape.parts[2].obb, 1);
            assert!(moved.corner_distance(&asm.shape.parts[3].obb) < 1e-9);
        }
        assert_eq!(asm.shape.parts[3].provenance.as_ref().unwrap().part, 3);
    }

    #[test]
    fn a_turned_source_turns_its_boxes_and_symmetries_about_its_centroid() {
        let a = source();
        let r = *nalgebra::Rotation3::from_axis_angle(&Vec3::y_axis(), std::f64::consts::FRAC_PI_2).matrix();
        let asm = assemble(&[Source {
            rotation: r,
            ..Source::whole(&a)
        }])
        .unwrap();
        let plain = assemble(&[Source::whole(&a)]).unwrap();
        for (t, p) in asm.shape.parts.iter().zip(&plain.shape.parts) {
            // Centroid-aligned boxes turn about the origin.
            assert!(t.obb.corner_distance(&p.obb.transformed(&r, &Vec3::zeros())) < 1e-9);
        }
        let h = asm.shape.hierarchy.as_ref().unwrap();
        if let Node::Sym { symmetry, .. } = h.nodes.iter().find(|n| matches!(n, Node::Sym { .. })).unwrap() {
            let moved = symmetry.apply(&asm.shape.parts[2].obb, 1);
            assert!(moved.corner_distance(&asm.shape.parts[3].obb) < 1e-9);
        }
        let bad = assemble(&[Source {
            rotation: Matrix3::identity() * 2.0,
            ..Source::whole(&a)
        }]);
        assert!(bad.unwrap_err().to_string().contains("not a rotation"));
    }

    #[test]
    fn bad_selections_are_refused() {
        let a = source();
        let err = |parts: Vec<usize>| {
            assemble(&[Source {
                shape: &a,
                parts: Some(parts),
                ..Source::whole(&a)
            }])
            .unwrap_err()
            .to_string()
        };
        assert!(err(vec![7]).contains("part 7 does not exist"));
        assert!(err(vec![1, 1]).contains("chosen twice"));
        assert!(err(vec![]).contains("no parts"));
        let mut s = Source::whole(&a);
        s.scale = 0.0;
        assert!(assemble(&[s]).unwrap_err().to_string().contains("scale"));
    }
}
