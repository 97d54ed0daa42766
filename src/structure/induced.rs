//! The subtree of a hierarchy induced by some of its parts ([`induced_hierarchy`]): what a
//! source contributes to a composition, and what training's merge corruptions join.

use crate::structure::{Hierarchy, Node, NodeId};

/// The subtree of `h` induced by the parts `keep` (renumbered `0..keep.len()` in the order of
/// `keep`). Nodes left with one child collapse into it. A symmetry group with implied instances
/// is kept when any generator leaf is kept. A group with explicit copies is kept whole only when
/// all of its parts ([`Hierarchy::all_parts`]) are kept; otherwise it becomes the induced
/// subtree of its generator (where nested groups that are still whole stay groups) followed by
/// its kept copies as plain leaves, joined left to right by adjacency nodes.
pub fn induced_hierarchy(h: &Hierarchy, keep: &[usize]) -> Option<Hierarchy> {
    let max = keep.iter().copied().max()?;
    let mut new_index = vec![usize::MAX; max + 1];
    for (i, &p) in keep.iter().enumerate() {
        new_index[p] = i;
    }
    let kept = |p: usize| p <= max && new_index[p] != usize::MAX;
    let mut out = Hierarchy {
        root: 0,
        nodes: vec![],
    };

    fn chain(out: &mut Hierarchy, ids: Vec<NodeId>) -> Option<NodeId> {
        ids.into_iter()
            .reduce(|acc, id| out.push(Node::Adj { left: acc, right: id }))
    }

    fn go(
        h: &Hierarchy,
        id: NodeId,
        out: &mut Hierarchy,
        kept: &dyn Fn(usize) -> bool,
        idx: &[usize],
    ) -> Option<NodeId> {
        match &h.nodes[id] {
            Node::Leaf { part } => kept(*part).then(|| out.push(Node::Leaf { part: idx[*part] })),
            Node::Adj { left, right } => {
                let l = go(h, *left, out, kept, idx);
                let r = go(h, *right, out, kept, idx);
                match (l, r) {
                    (Some(l), Some(r)) => Some(out.push(Node::Adj { left: l, right: r })),
                    (one, None) | (None, one) => one,
                }
            }
            Node::Sym {
                child,
                symmetry,
                copies,
            } if copies.is_empty() => {
                let c = go(h, *child, out, kept, idx)?;
                Some(out.push(Node::Sym {
                    child: c,
                    symmetry: *symmetry,
                    copies: vec![],
                }))
            }
            Node::Sym {
                child,
                symmetry,
                copies,
            } => {
                let whole = h.all_parts(id).iter().all(|&p| kept(p));
                // With every part kept, the generator comes back unchanged.
                let gen = go(h, *child, out, kept, idx);
                if whole {
                    return Some(out.push(Node::Sym {
                        child: gen?,
                        symmetry: *symmetry,
                        copies: copies.iter().map(|&p| idx[p]).collect(),
                    }));
                }
                let rest: Vec<NodeId> = gen
                    .into_iter()
                    .chain(
                        copies
                            .iter()
                            .filter(|&&p| kept(p))
                            .map(|&p| out.push(Node::Leaf { part: idx[p] }))
                            .collect::<Vec<_>>(),
                    )
                    .collect();
                let plain = chain(out, rest)?;
                // The generator parts whose every instance is kept can stay a group of their
                // own, the rest joining as leaves: kept when that leaves more parts grouped
                // (a chair missing one leg keeps its mirrored sides a mirrored pair).
                match regroup_complete_orbits(h, id, out, kept, idx) {
                    Some(group) if grouped_parts(out, group) > grouped_parts(out, plain) => Some(group),
                    _ => Some(plain),
                }
            }
        }
    }

    /// The symmetry group `id` (explicit copies, some parts dropped) restricted to the generator
    /// parts whose whole orbit is kept, followed by the other kept parts as leaves.
    fn regroup_complete_orbits(
        h: &Hierarchy,
        id: NodeId,
        out: &mut Hierarchy,
        kept: &dyn Fn(usize) -> bool,
        idx: &[usize],
    ) -> Option<NodeId> {
        let Node::Sym {
            child,
            symmetry,
            copies,
        } = &h.nodes[id]
        else {
            return None;
        };
        let gens = h.all_parts(*child);
        let m = gens.len();
        let n = copies.len() / m;
        let orbit = |j: usize| std::iter::once(gens[j]).chain((0..n).map(move |k| copies[k * m + j]));
        let complete: Vec<bool> = (0..m).map(|j| orbit(j).all(kept)).collect();
        if !complete.iter().any(|&c| c) {
            return None;
        }
        let in_complete =
            |p: usize| kept(p) && gens.iter().position(|&g| g == p).is_some_and(|j| complete[j]);
        let generator = go(h, *child, out, &in_complete, idx)?;
        // Copies in the order of the new generator's parts.
        let mut new_copies = Vec::new();
        let new_gens = out.all_parts(generator);
        for k in 0..n {
            for &p in &new_gens {
                let j = (0..m).find(|&j| kept(gens[j]) && idx[gens[j]] == p)?;
                new_copies.push(idx[copies[k * m + j]]);
            }
        }
        let group = out.push(Node::Sym {
            child: generator,
            symmetry: *symmetry,
            copies: new_copies,
        });
        let mut ids = vec![group];
        for j in (0..m).filter(|&j| !complete[j]) {
            for p in orbit(j).filter(|&p| kept(p)) {
                ids.push(out.push(Node::Leaf { part: idx[p] }));
            }
        }
        chain(out, ids)
    }

    /// Parts under symmetry groups with explicit copies in the subtree at `id`.
    fn grouped_parts(h: &Hierarchy, id: NodeId) -> usize {
        match &h.nodes[id] {
            Node::Leaf { .. } => 0,
            Node::Adj { left, right } => grouped_parts(h, *left) + grouped_parts(h, *right),
            Node::Sym { copies, .. } if !copies.is_empty() => h.all_parts(id).len(),
            Node::Sym { child, .. } => grouped_parts(h, *child),
        }
    }

    let root = go(h, h.root, &mut out, &kept, &new_index)?;
    out.root = root;
    Some(out.compacted())
}
