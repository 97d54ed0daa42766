//! The part hierarchy of an executed program. Each block becomes a subtree over its units:
//! a leaf cuboid, a `reflect`/`translate` group (a [`Node::Sym`] with the generator's subtree
//! as child and the copies' parts listed as its explicit copies; over a sub-program cuboid the
//! copies are the parts of the copies' blocks), or the subtree of a sub-program block (which
//! replaces the cuboid it refines). The units of a block are merged by the
//! contact-based builder, run on one representative box per unit, and then the units'
//! subtrees are put in place of the builder's leaves.

use super::checks::SYMMETRY_TOL;
use super::exec::{ExecError, FailKind};
use super::world::{Content, ExecBlock, Executed};
use crate::geom::{Obb, Symmetry, Vec3};
use crate::structure::builder::{build_hierarchy, BuildOptions};
use crate::structure::{Hierarchy, Node, NodeId, Part, Provenance, Shape};

/// How the `reflect`/`translate` groups of a program ended up in its hierarchy.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct HierarchyStats {
    /// Groups that became symmetry nodes, by kind.
    pub reflect_nodes: usize,
    /// Translate groups that became symmetry nodes.
    pub translate_nodes: usize,
    /// Groups over a sub-program cuboid whose copies' parts are not the instances of the
    /// generator's parts one to one: generator and copies stay separate subtrees.
    pub subprogram_groups: usize,
    /// Groups whose copies are not the generator's instances within [`SYMMETRY_TOL`].
    pub mismatched: usize,
    /// Groups sharing a cuboid with an earlier group.
    pub overlapping: usize,
    /// Groups the symmetry type cannot hold (too many instances, zero step).
    pub invalid: usize,
}

impl HierarchyStats {
    /// Adds the counts of another program.
    pub fn add(&mut self, o: &HierarchyStats) {
        self.reflect_nodes += o.reflect_nodes;
        self.translate_nodes += o.translate_nodes;
        self.subprogram_groups += o.subprogram_groups;
        self.mismatched += o.mismatched;
        self.overlapping += o.overlapping;
        self.invalid += o.invalid;
    }
}

/// One unit of a block: the item it starts at, its representative box and its subtree.
struct Unit {
    first: usize,
    rep: Obb,
    tree: Hierarchy,
}

/// The shape of an executed program: one part per leaf-level cuboid (in the reference's scene
/// order; symmetry copies hold exactly the generator's instances) and its hierarchy.
pub fn build_shape(
    exec: &Executed,
    id: &str,
    category: Option<&str>,
    opts: &BuildOptions,
) -> Result<(Shape, HierarchyStats), ExecError> {
    let mut boxes = exec.parts.clone();
    let mut stats = HierarchyStats::default();
    let fail = |message: String| ExecError {
        kind: FailKind::Hierarchy,
        block: exec.blocks[0].program.clone(),
        line: 0,
        stmt: String::new(),
        message,
    };
    let tree = block_tree(exec, 0, &mut boxes, &mut stats, opts)
        .ok_or_else(|| fail("the program makes no cuboids".into()))?
        .compacted();
    let parts = boxes
        .into_iter()
        .enumerate()
        .map(|(k, obb)| Part {
            obb,
            label: None,
            mesh: None,
            provenance: Some(Provenance {
                shape: id.to_string(),
                part: k,
            }),
        })
        .collect();
    let mut shape = Shape::new(id, parts, Some(tree));
    shape.category = category.map(str::to_string);
    shape.validate().map_err(|e| fail(e.to_string()))?;
    Ok((shape, stats))
}

fn block_tree(
    exec: &Executed,
    id: usize,
    boxes: &mut [Obb],
    stats: &mut HierarchyStats,
    opts: &BuildOptions,
) -> Option<Hierarchy> {
    let b = &exec.blocks[id];
    let mut used = vec![false; b.items.len()];
    let mut units: Vec<Unit> = Vec::new();
    for g in &b.groups {
        let members: Vec<usize> = std::iter::once(g.generator)
            .chain(g.copies.iter().copied())
            .collect();
        if members.iter().any(|&m| used[m]) {
            stats.overlapping += 1;
            continue;
        }
        let leaf = |i: usize| match b.items[i].content {
            Content::Leaf(p) => Some(p),
            Content::Block(_) => None,
        };
        let (Some(gen), Some(copies)) = (
            leaf(g.generator),
            g.copies.iter().map(|&c| leaf(c)).collect::<Option<Vec<_>>>(),
        ) else {
            match subprogram_unit(exec, b, g, boxes, stats, opts) {
                Some(unit) => {
                    units.push(unit);
                    for m in members {
                        used[m] = true;
                    }
                }
                None => stats.subprogram_groups += 1,
            }
            continue;
        };
        if g.error > SYMMETRY_TOL {
            stats.mismatched += 1;
            continue;
        }
        let Ok(symmetry) = g.symmetry.validated() else {
            stats.invalid += 1;
            continue;
        };
        for (k, &c) in copies.iter().enumerate() {
            boxes[c] = symmetry.apply(&boxes[gen], k as u32 + 1);
        }
        let instances: Vec<Obb> = std::iter::once(gen)
            .chain(copies.iter().copied())
            .map(|p| boxes[p])
            .collect();
        match symmetry {
            Symmetry::Translate { .. } => stats.translate_nodes += 1,
            _ => stats.reflect_nodes += 1,
        }
        units.push(Unit {
            first: *members.iter().min().unwrap_or(&g.generator),
            rep: enclosing_box(b, &instances),
            tree: Hierarchy {
                root: 1,
                nodes: vec![
                    Node::Leaf { part: gen },
                    Node::Sym {
                        child: 0,
                        symmetry,
                        copies,
                    },
                ],
            },
        });
        for m in members {
            used[m] = true;
        }
    }
    for (i, item) in b.items.iter().enumerate() {
        if used[i] {
            continue;
        }
        let tree = match item.content {
            Content::Leaf(p) => Hierarchy::leaf(p),
            Content::Block(child) => match block_tree(exec, child, boxes, stats, opts) {
                Some(t) => t,
                // A sub-program without cuboids leaves nothing, as in the reference.
                None => continue,
            },
        };
        units.push(Unit {
            first: i,
            rep: item.obb,
            tree,
        });
    }
    units.sort_by_key(|u| u.first);
    match units.len() {
        0 => None,
        1 => units.pop().map(|u| u.tree),
        _ => {
            let reps: Vec<Obb> = units.iter().map(|u| u.rep).collect();
            // The program states its own symmetry (reflect / translate); units are grouped by
            // contact only, so the builder's symmetry detection stays off here.
            let contact_only = BuildOptions {
                reflections: false,
                rotations: false,
                translations: false,
                translation_pairs: false,
                ..opts.clone()
            };
            let h = build_hierarchy(&reps, &contact_only);
            let trees: Vec<Hierarchy> = units.into_iter().map(|u| u.tree).collect();
            Some(substitute(&h, &trees))
        }
    }
}

/// A `reflect`/`translate` group over a sub-program cuboid as one symmetry node: the
/// generator's subtree as child and every part of the copies' blocks as explicit copies, each
/// matched to the instance of a generator part it realises (within [`SYMMETRY_TOL`], then set
/// to it exactly). `None` (the caller keeps the blocks as separate subtrees) when a copy is
/// not a sub-program, the group is not representable, or the parts do not match one to one.
fn subprogram_unit(
    exec: &Executed,
    b: &ExecBlock,
    g: &super::world::Group,
    boxes: &mut [Obb],
    stats: &mut HierarchyStats,
    opts: &BuildOptions,
) -> Option<Unit> {
    let block = |i: usize| match b.items[i].content {
        Content::Block(k) => Some(k),
        Content::Leaf(_) => None,
    };
    let gen_block = block(g.generator)?;
    let copy_blocks: Vec<usize> = g.copies.iter().map(|&c| block(c)).collect::<Option<_>>()?;
    let symmetry = g.symmetry.validated().ok()?;
    if copy_blocks.len() + 1 != symmetry.count() as usize {
        return None;
    }
    // Matching only reads `boxes`; the generator's subtree is built (and its own symmetry
    // copies snapped) on a scratch copy and committed once everything matched.
    let mut trial = boxes.to_vec();
    let mut trial_stats = HierarchyStats::default();
    let tree = block_tree(exec, gen_block, &mut trial, &mut trial_stats, opts)?;
    let gen_parts = tree.all_parts(tree.root);
    let mut copies = Vec::with_capacity(gen_parts.len() * copy_blocks.len());
    for (k, &cb) in copy_blocks.iter().enumerate() {
        let mut pool = block_parts(exec, cb);
        if pool.len() != gen_parts.len() {
            return None;
        }
        for &p in &gen_parts {
            let want = symmetry.apply(&trial[p], k as u32 + 1);
            let (i, d) = pool
                .iter()
                .enumerate()
                .map(|(i, &c)| (i, super::world::corner_distance(&want, &trial[c])))
                .min_by(|a, b| a.1.total_cmp(&b.1))?;
            if d > SYMMETRY_TOL {
                return None;
            }
            let c = pool.swap_remove(i);
            trial[c] = want;
            copies.push(c);
        }
    }
    boxes.copy_from_slice(&trial);
    stats.add(&trial_stats);
    match symmetry {
        Symmetry::Translate { .. } => stats.translate_nodes += 1,
        _ => stats.reflect_nodes += 1,
    }
    let mut instances = vec![b.items[g.generator].obb];
    instances.extend(g.copies.iter().map(|&c| b.items[c].obb));
    let mut out = Hierarchy {
        root: 0,
        nodes: Vec::new(),
    };
    let child = graft(&mut out, &tree);
    out.root = out.push(Node::Sym {
        child,
        symmetry,
        copies,
    });
    Some(Unit {
        first: std::iter::once(g.generator)
            .chain(g.copies.iter().copied())
            .min()?,
        rep: enclosing_box(b, &instances),
        tree: out,
    })
}

/// Every leaf-level part made under executed block `id` (its sub-programs included).
fn block_parts(exec: &Executed, id: usize) -> Vec<usize> {
    let mut out = Vec::new();
    let mut stack = vec![id];
    while let Some(k) = stack.pop() {
        for item in &exec.blocks[k].items {
            match item.content {
                Content::Leaf(p) => out.push(p),
                Content::Block(c) => stack.push(c),
            }
        }
    }
    out
}

/// The box around `instances` with the block's axes.
fn enclosing_box(b: &ExecBlock, instances: &[Obb]) -> Obb {
    let r = b.rotation();
    let origin = b.placement.pos;
    let rt = r.transpose();
    let mut lo = Vec3::repeat(f64::INFINITY);
    let mut hi = Vec3::repeat(f64::NEG_INFINITY);
    for o in instances {
        for p in o.corners() {
            let l = rt * (p - origin);
            lo = lo.inf(&l);
            hi = hi.sup(&l);
        }
    }
    let mid = (lo + hi) * 0.5;
    Obb::from_frame(
        origin + r * mid,
        (hi - lo).sup(&Vec3::repeat(crate::geom::obb::MIN_LENGTH)),
        r.column(0).into_owned(),
        r.column(1).into_owned(),
    )
}

/// Replaces leaf `u` of the builder's tree `h` (over units) by unit `u`'s subtree. A symmetry
/// the builder found is kept when it lists copies over single-leaf units; otherwise its
/// units are joined by adjacency, since their own subtrees already say what they are.
pub fn substitute(h: &Hierarchy, units: &[Hierarchy]) -> Hierarchy {
    let mut out = Hierarchy {
        root: 0,
        nodes: Vec::new(),
    };
    // Children before parents, so every child is already placed (no recursion: trees over
    // many units are deep).
    let mut placed = vec![0; h.nodes.len()];
    for id in h.post_order() {
        placed[id] = match &h.nodes[id] {
            Node::Leaf { part } => graft(&mut out, &units[*part]),
            Node::Adj { left, right } => out.push(Node::Adj {
                left: placed[*left],
                right: placed[*right],
            }),
            Node::Sym {
                child,
                symmetry,
                copies,
            } => {
                let gen = match h.nodes[*child] {
                    Node::Leaf { part } => single_leaf(&units[part]),
                    _ => None,
                };
                let copy_parts: Option<Vec<usize>> = copies.iter().map(|&c| single_leaf(&units[c])).collect();
                match (gen, copy_parts) {
                    (Some(_), Some(copy_parts)) if !copies.is_empty() => out.push(Node::Sym {
                        child: placed[*child],
                        symmetry: *symmetry,
                        copies: copy_parts,
                    }),
                    _ => {
                        let mut node = placed[*child];
                        for &c in copies {
                            let right = graft(&mut out, &units[c]);
                            node = out.push(Node::Adj { left: node, right });
                        }
                        node
                    }
                }
            }
        };
    }
    out.root = placed[h.root];
    out
}

fn graft(out: &mut Hierarchy, t: &Hierarchy) -> NodeId {
    t.graft_into(t.root, out, &|p| p)
}

fn single_leaf(t: &Hierarchy) -> Option<usize> {
    match t.nodes[t.root] {
        Node::Leaf { part } => Some(part),
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn substitute_puts_unit_trees_in_place() {
        // Builder tree over 3 units: adj(adj(u0, u1), u2).
        let h = Hierarchy {
            root: 4,
            nodes: vec![
                Node::Leaf { part: 0 },
                Node::Leaf { part: 1 },
                Node::Adj { left: 0, right: 1 },
                Node::Leaf { part: 2 },
                Node::Adj { left: 2, right: 3 },
            ],
        };
        let sym = Symmetry::Reflect {
            normal: Vec3::x(),
            point: Vec3::zeros(),
        };
        let units = vec![
            Hierarchy::leaf(4),
            Hierarchy {
                root: 1,
                nodes: vec![
                    Node::Leaf { part: 0 },
                    Node::Sym {
                        child: 0,
                        symmetry: sym,
                        copies: vec![3],
                    },
                ],
            },
            Hierarchy::join(&Hierarchy::leaf(1), &Hierarchy::leaf(2), 0),
        ];
        let s = substitute(&h, &units);
        s.validate(5).unwrap();
        assert_eq!(s.leaf_parts(s.root), vec![4, 0, 1, 2]);
        assert_eq!(s.type_counts(), (4, 3, 1));
        // A builder symmetry over single leaves is kept with parts as copies; over a
        // compound unit it becomes adjacency.
        let hs = Hierarchy {
            root: 1,
            nodes: vec![
                Node::Leaf { part: 0 },
                Node::Sym {
                    child: 0,
                    symmetry: sym,
                    copies: vec![1],
                },
            ],
        };
        let kept = substitute(&hs, &[Hierarchy::leaf(7), Hierarchy::leaf(3)]);
        assert!(matches!(&kept.nodes[kept.root], Node::Sym { copies, .. } if copies == &vec![3]));
        let joined = substitute(&hs, &[units[2].clone(), Hierarchy::leaf(0)]);
        joined.validate(3).unwrap();
        assert_eq!(joined.type_counts(), (3, 2, 0));
    }
}
