//! How well the hierarchy builder recovers GRASS's own symmetry groups. Every GRASS chair's
//! implied instances are expanded into explicit boxes; the truth is every group the GRASS tree
//! expresses (each symmetry node's boxes, and each instance of a group nested in another's
//! generator: the two legs of either side of a reflect-over-reflect leg set). The builder runs
//! on the bare boxes with and without symmetry between substructures (`nested` / `flat`), and
//! its groups are scored by `evaluate_symmetry_recovery`.
//!
//! `cargo run --release --example grass_check [-- <grass-chairs dir>]`

use anyhow::Result;
use scores::geom::contact::{shape_diagonal, ContactGraph};
use scores::geom::Obb;
use scores::io::grass::{decode_all, GrassData};
use scores::io::ImportOptions;
use scores::structure::builder::{build_hierarchy, evaluate_symmetry_recovery, BuildOptions};
use scores::structure::{Hierarchy, Node, NodeId, Shape};

/// Boxes of the subtree `id` with implied instances expanded, the groups it expresses (box
/// indices) and whether each group nests another (same order as the groups).
fn expand(s: &Shape, h: &Hierarchy, id: NodeId) -> (Vec<Obb>, Vec<(Vec<usize>, bool)>) {
    match &h.nodes[id] {
        Node::Leaf { part } => (vec![s.parts[*part].obb], vec![]),
        Node::Adj { left, right } => {
            let (mut b, mut g) = expand(s, h, *left);
            let (rb, rg) = expand(s, h, *right);
            let off = b.len();
            g.extend(
                rg.into_iter()
                    .map(|(x, n)| (x.into_iter().map(|i| i + off).collect(), n)),
            );
            b.extend(rb);
            (b, g)
        }
        Node::Sym { child, symmetry, .. } => {
            let (gb, gg) = expand(s, h, *child);
            let n = gb.len();
            let mut b = Vec::with_capacity(n * symmetry.count() as usize);
            let mut g = Vec::new();
            for k in 0..symmetry.count() {
                b.extend(gb.iter().map(|x| symmetry.apply(x, k)));
                let off = k as usize * n;
                g.extend(
                    gg.iter()
                        .map(|(x, nest)| (x.iter().map(|i| i + off).collect(), *nest)),
                );
            }
            let nests = !gg.is_empty() && matches!(h.nodes[*child], Node::Sym { .. });
            g.push(((0..b.len()).collect(), nests));
            (b, g)
        }
    }
}

/// Kind and size of the smallest GRASS group holding `legs`, e.g. `rotate x5 (5 legs)`.
fn grass_kind(h: &Hierarchy, groups: &[(Vec<usize>, bool)], legs: &[usize]) -> String {
    // Groups come out of `expand` children first, in post-order of the symmetry nodes (the
    // instances of inner groups first): match by size against the node order.
    let syms: Vec<NodeId> = h
        .post_order()
        .into_iter()
        .filter(|&id| matches!(h.nodes[id], Node::Sym { .. }))
        .collect();
    let smallest = groups
        .iter()
        .filter(|(g, _)| legs.iter().all(|l| g.contains(l)))
        .min_by_key(|(g, _)| g.len());
    let Some((g, _)) = smallest else {
        return "none".into();
    };
    // Without nesting (none in GRASS) each node yields exactly one group, in node order.
    let at = groups.iter().position(|(x, _)| x == g).unwrap_or(0);
    let kind = syms
        .get(at)
        .and_then(|&id| match &h.nodes[id] {
            Node::Sym { symmetry, .. } => Some(format!("{} x{}", symmetry.kind_name(), symmetry.count())),
            _ => None,
        })
        .unwrap_or_else(|| "?".into());
    format!("{kind} ({} legs, {} boxes)", legs.len(), g.len())
}

fn main() -> Result<()> {
    let dir = std::env::args()
        .nth(1)
        .map(std::path::PathBuf::from)
        .unwrap_or_else(|| scores::shared_data_dir().join("grass-chairs"));
    let data = GrassData::read(&dir)?;
    let decoded = decode_all(&data, &ImportOptions::default())?;
    let nested = BuildOptions::default();
    let flat = BuildOptions {
        nested: false,
        ..BuildOptions::default()
    };
    // [nested, flat] x (recovered, found); expected; nested-truth groups recovered.
    let mut rec = [0usize; 2];
    let mut found = [0usize; 2];
    let mut expected = 0;
    let (mut nest_total, mut nest_rec) = (0usize, [0usize; 2]);
    let mut shapes_all = [0usize; 2];
    let mut seconds = [0.0f64; 2];
    let mut boxes_total = 0;
    // Leg sets (boxes reaching the floor, GRASS chairs are y-up) held by one group:
    // [GRASS, nested, flat], and by kind of the GRASS group holding them.
    let (mut leg_sets, mut legs_one) = (0usize, [0usize; 3]);
    let mut grass_kinds: std::collections::BTreeMap<String, usize> = Default::default();
    for (d, _) in &decoded.kept {
        let s = &d.shape;
        let Some(h) = &s.hierarchy else { continue };
        let (boxes, groups) = expand(s, h, h.root);
        boxes_total += boxes.len();
        let truth: Vec<Vec<usize>> = groups.iter().map(|(g, _)| g.clone()).collect();
        expected += truth.len();
        nest_total += groups.iter().filter(|(_, n)| *n).count();
        let floor = boxes.iter().map(|b| b.aabb().0.y).fold(f64::MAX, f64::min);
        let top = boxes.iter().map(|b| b.aabb().1.y).fold(f64::MIN, f64::max);
        let legs: Vec<usize> = (0..boxes.len())
            .filter(|&i| boxes[i].aabb().0.y <= floor + 0.02 * (top - floor))
            .collect();
        let holds = |gs: &[Vec<usize>]| gs.iter().any(|g| legs.iter().all(|l| g.contains(l)));
        if legs.len() >= 2 {
            leg_sets += 1;
            if holds(&truth) {
                legs_one[0] += 1;
                // The smallest GRASS group holding them, by kind of its node.
                let kind = grass_kind(h, &groups, &legs);
                *grass_kinds.entry(kind).or_default() += 1;
            }
        }
        for (k, opts) in [&nested, &flat].into_iter().enumerate() {
            let t = std::time::Instant::now();
            let built = build_hierarchy(&boxes, opts);
            if legs.len() >= 2 {
                let held = (0..built.nodes.len())
                    .filter(|&id| matches!(built.nodes[id], Node::Sym { .. }))
                    .any(|id| {
                        let p = built.all_parts(id);
                        legs.iter().all(|l| p.contains(l))
                    });
                legs_one[k + 1] += held as usize;
            }
            seconds[k] += t.elapsed().as_secs_f64();
            built.validate(boxes.len())?;
            let r = evaluate_symmetry_recovery(&built, &boxes, &truth);
            rec[k] += r.recovered;
            found[k] += r.found;
            if r.recovered == r.expected && r.found == r.expected {
                shapes_all[k] += 1;
            }
            // Nested truth groups recovered under one node.
            let one = evaluate_symmetry_recovery(
                &built,
                &boxes,
                &groups
                    .iter()
                    .filter(|(_, n)| *n)
                    .map(|(g, _)| g.clone())
                    .collect::<Vec<_>>(),
            );
            nest_rec[k] += one.recovered;
        }
    }
    // Nesting census of the GRASS trees: symmetry nodes with another one below them, and
    // generators of several boxes (whether those boxes touch, within 2% of the diagonal).
    let (mut sym_nodes, mut sym_over_sym) = (0usize, 0usize);
    let (mut multi, mut connected) = (0usize, 0usize);
    for (d, _) in &decoded.kept {
        let Some(h) = &d.shape.hierarchy else { continue };
        let placed: Vec<Obb> = d.shape.placed_boxes().iter().map(|b| b.obb).collect();
        let tol = 0.02 * shape_diagonal(&placed);
        for id in h.post_order() {
            if let Node::Sym { child, .. } = &h.nodes[id] {
                let gen = h.leaf_parts(*child);
                if gen.len() > 1 {
                    multi += 1;
                    let g: Vec<Obb> = gen.iter().map(|&p| d.shape.parts[p].obb).collect();
                    connected += ContactGraph::build_abs(&g, tol).is_connected() as usize;
                }
                sym_nodes += 1;
                let mut stack = vec![*child];
                let mut below = false;
                while let Some(x) = stack.pop() {
                    below |= matches!(h.nodes[x], Node::Sym { .. });
                    stack.extend(h.nodes[x].children());
                }
                sym_over_sym += below as usize;
            }
        }
    }
    // In the raw post-order op lists a symmetry over a symmetry is two consecutive sym ops.
    let raw = (0..data.shapes)
        .map(|i| {
            data.ops_of(i)
                .windows(2)
                .filter(|w| w[0] == 2.0 && w[1] == 2.0)
                .count()
        })
        .sum::<usize>();
    println!(
        "GRASS trees: {sym_nodes} symmetry nodes, {sym_over_sym} with a symmetry node in their \
         generator; consecutive sym ops in the raw op lists: {raw}; {multi} generators of \
         several boxes, {connected} of them connected"
    );
    let n = decoded.kept.len();
    println!(
        "leg sets (>= 2 boxes reaching the floor): {leg_sets}; under one symmetry node: GRASS {}, builder nested {}, builder flat {}",
        legs_one[0], legs_one[1], legs_one[2]
    );
    println!("  GRASS groups holding a leg set, by kind (and leg count): {grass_kinds:?}");
    println!("GRASS chairs: {n} shapes, {boxes_total} boxes with instances expanded, {expected} groups in the GRASS trees ({nest_total} of them groups of groups)");
    for (k, name) in ["nested", "flat"].iter().enumerate() {
        println!(
            "{name:7} recall {:.3} ({}/{expected})  precision {:.3} ({}/{})  groups of groups recovered {}/{nest_total}  shapes with every group exact {}/{n}  build {:.2} ms/shape",
            rec[k] as f64 / expected as f64,
            rec[k],
            rec[k] as f64 / found[k] as f64,
            rec[k],
            found[k],
            nest_rec[k],
            shapes_all[k],
            1e3 * seconds[k] / n as f64
        );
    }
    Ok(())
}
