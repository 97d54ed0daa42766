//! Symmetry between whole substructures (GRASS's nested groups): two reflection pairs of legs
//! related by a second reflection, rows of equal modules, two equal arm assemblies.
//!
//! A node of the builder's forest is seen as its parts in [`crate::structure::Hierarchy::all_parts`]
//! order. A group over nodes `N_0 .. N_{c-1}` (same part count `G`) is a symmetry `S` and a
//! bijection such that instance `k` of part `N_0[j]` matches a part of `N_k` within the
//! builder's matching tolerance: that part becomes `copies[(k - 1) * G + j]` of a
//! [`crate::structure::Node::Sym`] over `N_0`. Reflections (pairs) and translations (pairs and
//! chains) are detected; rotations among substructures are not (rings of single parts are, and
//! their members' partners form rings of their own).

use super::{canonical_sign, Ctx};
use crate::geom::symmetry::MAX_INSTANCES;
use crate::geom::{Obb, Symmetry, Vec3};
use std::collections::BTreeSet;

/// A detected group over forest nodes (indices into the node list given to [`node_groups`]).
#[derive(Debug, Clone, PartialEq)]
pub(super) struct NodeGroup {
    pub symmetry: Symmetry,
    /// Generator node first, then the node realising each instance in order.
    pub members: Vec<usize>,
    /// `copies[(k - 1) * G + j]` is the part realising instance `k` of generator part `j`.
    pub copies: Vec<usize>,
}

/// A candidate with what ranks it: more parts first, then chains (1) over reflections (2) over
/// translation pairs (3), then the members' smallest parts.
struct Ranked {
    group: NodeGroup,
    parts: usize,
    rank: u8,
    key: Vec<usize>,
}

/// For each image (instance of generator part `gen[j]`), an unused part of `target` it matches;
/// the closest wins, ties go to the smaller part. `None` unless every image finds one.
fn match_images(ctx: &Ctx, images: &[Obb], gen: &[usize], target: &[usize]) -> Option<Vec<usize>> {
    let mut used = vec![false; target.len()];
    let mut out = Vec::with_capacity(images.len());
    for (image, &g) in images.iter().zip(gen) {
        let mut best: Option<(f64, usize)> = None;
        for (t, &q) in target.iter().enumerate() {
            let tol = ctx.tol(g, q);
            if used[t] || !ctx.similar(g, q, tol) {
                continue;
            }
            if let Some(d) = ctx.matches(image, q, tol) {
                if best.is_none_or(|(bd, bt)| d < bd || (d == bd && q < target[bt])) {
                    best = Some((d, t));
                }
            }
        }
        let (_, t) = best?;
        used[t] = true;
        out.push(target[t]);
    }
    Some(out)
}

/// Instance `k` of every generator part.
fn images(ctx: &Ctx, s: &Symmetry, gen: &[usize], k: u32) -> Vec<Obb> {
    gen.iter().map(|&g| s.apply(&ctx.boxes[g], k)).collect()
}

/// The reflection fitted to all correspondences `gen[j] -> copy[j]` (mean of the sign-aligned
/// directions, plane through the mean midpoint), if they define one.
fn fit_reflection(ctx: &Ctx, gen: &[usize], copy: &[usize], seed: Vec3) -> Option<Symmetry> {
    let mut n = Vec3::zeros();
    let mut mid = Vec3::zeros();
    for (&g, &c) in gen.iter().zip(copy) {
        let d = ctx.center(c) - ctx.center(g);
        n += d * d.dot(&seed).signum();
        mid += (ctx.center(c) + ctx.center(g)) * 0.5;
    }
    let normal = canonical_sign(n.try_normalize(1e-300)?);
    Some(Symmetry::Reflect {
        normal,
        point: mid / gen.len() as f64,
    })
}

/// Verified symmetries taking node `a` onto node `b` (same part count): the bisector plane or
/// the translation of the first part of `a` onto each similar part of `b`, each refitted to all
/// correspondences when the refit still verifies.
fn pair_symmetries(ctx: &Ctx, a: &[usize], b: &[usize]) -> Vec<(Symmetry, Vec<usize>, u8)> {
    let mut out = Vec::new();
    let g = a[0];
    for &q in b {
        let tol = ctx.tol(g, q);
        if !ctx.similar(g, q, tol) {
            continue;
        }
        let d = ctx.center(q) - ctx.center(g);
        let len = d.norm();
        if len <= tol || !len.is_finite() {
            continue;
        }
        let verify = |s: &Symmetry| match_images(ctx, &images(ctx, s, a, 1), a, b);
        if ctx.opts.reflections {
            let seed = Symmetry::Reflect {
                normal: canonical_sign(d / len),
                point: ctx.center(g) + d * 0.5,
            };
            if let Some(m) = verify(&seed) {
                let refit = fit_reflection(ctx, a, &m, d)
                    .and_then(|s| verify(&s).map(|m2| (s, m2)))
                    .unwrap_or((seed, m));
                out.push((refit.0, refit.1, 2));
            }
        }
        if ctx.opts.translations || ctx.opts.translation_pairs {
            let seed = Symmetry::Translate {
                displacement: d,
                count: 2,
            };
            if let Some(m) = verify(&seed) {
                let mean = a
                    .iter()
                    .zip(&m)
                    .map(|(&g, &c)| ctx.center(c) - ctx.center(g))
                    .sum::<Vec3>()
                    / a.len() as f64;
                let refit = Symmetry::Translate {
                    displacement: mean,
                    count: 2,
                };
                let best = verify(&refit).map(|m2| (refit, m2)).unwrap_or((seed, m));
                out.push((best.0, best.1, 3));
            }
        }
    }
    out
}

/// Extends the translation `d` from node `first` into a chain of nodes (forward and backward),
/// orders it so the generator has the smaller first part, fits the step by least squares and
/// verifies every instance. Returns the group if the chain has at least 3 nodes.
fn translation_chain(
    ctx: &Ctx,
    nodes: &[&[usize]],
    first: usize,
    second: usize,
    d: Vec3,
) -> Option<NodeGroup> {
    let size = nodes[first].len();
    let mut chain = vec![first, second];
    for dir in [1.0, -1.0] {
        let mut k = if dir > 0.0 { 2.0 } else { 1.0 };
        while chain.len() < MAX_INSTANCES as usize {
            let step = d * (dir * k);
            let imgs: Vec<Obb> = nodes[first]
                .iter()
                .map(|&g| ctx.boxes[g].translated(&step))
                .collect();
            let next = (0..nodes.len())
                .filter(|x| !chain.contains(x) && nodes[*x].len() == size)
                .find(|&x| match_images(ctx, &imgs, nodes[first], nodes[x]).is_some());
            match next {
                Some(x) if dir > 0.0 => chain.push(x),
                Some(x) => chain.insert(0, x),
                None => break,
            }
            k += 1.0;
        }
    }
    if chain.len() < 3 {
        return None;
    }
    // chain[k] is (about) node `first` moved by a multiple of `d`, increasing with k.
    let min_part = |x: usize| nodes[x].iter().copied().min().unwrap_or(usize::MAX);
    let reversed = min_part(chain[chain.len() - 1]) < min_part(chain[0]);
    if reversed {
        chain.reverse();
    }
    let gen = nodes[chain[0]];
    let count = chain.len() as u32;
    // Correspondences under the seed step, then a least-squares step.
    let seed = Symmetry::Translate {
        displacement: if reversed { -d } else { d },
        count,
    };
    let correspond = |s: &Symmetry| -> Option<Vec<usize>> {
        let mut copies = Vec::with_capacity(gen.len() * (chain.len() - 1));
        for (k, &x) in chain.iter().enumerate().skip(1) {
            copies.extend(match_images(ctx, &images(ctx, s, gen, k as u32), gen, nodes[x])?);
        }
        Some(copies)
    };
    let copies = correspond(&seed)?;
    let (mut num, mut den) = (Vec3::zeros(), 0.0);
    for (i, &c) in copies.iter().enumerate() {
        let k = (i / gen.len() + 1) as f64;
        num += (ctx.center(c) - ctx.center(gen[i % gen.len()])) * k;
        den += k * k;
    }
    let fitted = Symmetry::Translate {
        displacement: num / den,
        count,
    };
    let (symmetry, copies) = match correspond(&fitted) {
        Some(c) => (fitted, c),
        None => (seed, copies),
    };
    symmetry.validated().ok()?;
    Some(NodeGroup {
        symmetry,
        members: chain,
        copies,
    })
}

/// Groups among `nodes` (each given by its parts in hierarchy order; nodes with fewer than two
/// parts never take part), disjoint, best first. With `with = Some(x)` only groups containing
/// node `x` are looked for. Deterministic: loops run in node order and ties are broken by parts.
pub(super) fn node_groups(ctx: &Ctx, nodes: &[&[usize]], with: Option<usize>) -> Vec<NodeGroup> {
    let min_part = |x: usize| nodes[x].iter().copied().min().unwrap_or(usize::MAX);
    let mut cands: Vec<Ranked> = Vec::new();
    let mut chains_seen: BTreeSet<Vec<usize>> = BTreeSet::new();
    let push = |cands: &mut Vec<Ranked>, group: NodeGroup, rank: u8| {
        let mut key: Vec<usize> = group.members.iter().map(|&x| min_part(x)).collect();
        key.sort_unstable();
        cands.push(Ranked {
            parts: nodes[group.members[0]].len() * group.members.len(),
            rank,
            key,
            group,
        });
    };
    for a in 0..nodes.len() {
        for b in 0..nodes.len() {
            // Each unordered pair once, generator = the node with the smaller part.
            if a == b || nodes[a].len() < 2 || nodes[a].len() != nodes[b].len() || min_part(a) > min_part(b) {
                continue;
            }
            if with.is_some_and(|x| x != a && x != b) {
                continue;
            }
            for (symmetry, copies, rank) in pair_symmetries(ctx, nodes[a], nodes[b]) {
                if let Symmetry::Translate { displacement, .. } = symmetry {
                    if ctx.opts.translations {
                        if let Some(chain) = translation_chain(ctx, nodes, a, b, displacement) {
                            let mut key = chain.members.clone();
                            key.sort_unstable();
                            if chains_seen.insert(key) {
                                push(&mut cands, chain, 1);
                            }
                            // A pair inside a longer row is not a group of its own.
                            continue;
                        }
                    }
                    if !ctx.opts.translation_pairs {
                        continue;
                    }
                }
                push(
                    &mut cands,
                    NodeGroup {
                        symmetry,
                        members: vec![a, b],
                        copies,
                    },
                    rank,
                );
            }
        }
    }
    cands.sort_by(|x, y| {
        y.parts
            .cmp(&x.parts)
            .then(x.rank.cmp(&y.rank))
            .then(x.key.cmp(&y.key))
            .then(x.group.copies.cmp(&y.group.copies))
    });
    let mut used = vec![false; nodes.len()];
    let mut out = Vec::new();
    for c in cands {
        if c.group.members.iter().any(|&m| used[m]) {
            continue;
        }
        for &m in &c.group.members {
            used[m] = true;
        }
        out.push(c.group);
    }
    out
}
