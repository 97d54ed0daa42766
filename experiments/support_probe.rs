//! Probe: real test chairs with one rear leg removed, restored by the support completion
//! (`cargo run --release --example support_probe -- data/grass`): the prior's mean internal
//! error of the original, the cut and the restored chair, and how far the new leg lands.
use scores::compose::edits::{apply, propose_support, Edit, EditKind};
use scores::compose::optimize::mean_internal_error;
use scores::compose::resample::NodeScorer;
use scores::io::load_shape;
use scores::model::Model;
use scores::structure::{Node, Shape};

fn mean(model: &Model, s: &Shape) -> f64 {
    let h = s.hierarchy.as_ref().unwrap();
    let e = model
        .node_errors(&s.boxes(), std::slice::from_ref(h))
        .unwrap()
        .remove(0);
    mean_internal_error(h, &e)
}

fn main() -> anyhow::Result<()> {
    let model = Model::open("chair")?;
    let dir = std::env::args().nth(1).unwrap();
    let mut rows = 0;
    let (mut s0, mut s1, mut s2, mut sd) = (0.0, 0.0, 0.0, 0.0);
    for i in 0..2400 {
        let Ok(shape) = load_shape(format!("{dir}/shapes/grass-{i:04}.json")) else {
            continue;
        };
        let h = shape.hierarchy.clone().unwrap();
        let floor = shape
            .boxes()
            .iter()
            .map(|b| b.aabb().0.y)
            .fold(f64::INFINITY, f64::min);
        let diag = shape.diagonal();
        // A reflection over an adjacency of two grounded leaves.
        let Some((a, b)) = h.nodes.iter().find_map(|n| match n {
            Node::Sym { child, copies, .. } if copies.is_empty() => match h.nodes[*child] {
                Node::Adj { left, right } => match (&h.nodes[left], &h.nodes[right]) {
                    (Node::Leaf { part: a }, Node::Leaf { part: b }) => Some((*a, *b)),
                    _ => None,
                },
                _ => None,
            },
            _ => None,
        }) else {
            continue;
        };
        let grounded = |p: usize| shape.parts[p].obb.aabb().0.y < floor + 0.03 * diag;
        if !grounded(a) || !grounded(b) {
            continue;
        }
        // Remove whichever leaves the shape tipping.
        for (keep, gone) in [(a, b), (b, a)] {
            let _ = keep;
            let Ok(cut) = apply(
                &shape,
                &Edit {
                    kind: EditKind::Remove { part: gone },
                    evidence: 1.0,
                },
            ) else {
                continue;
            };
            let Some(edit) = propose_support(&cut, 0.03) else {
                continue;
            };
            let restored = apply(&cut, &edit)?;
            let new = restored.parts.last().unwrap().obb;
            let d = new.corner_distance(&shape.parts[gone].obb) / diag;
            let (m0, m1, m2) = (mean(&model, &shape), mean(&model, &cut), mean(&model, &restored));
            if rows < 15 {
                println!(
                    "{} m {m0:.3} cut {m1:.3} restored {m2:.3} leg off {d:.3}",
                    shape.id
                );
            }
            rows += 1;
            s0 += m0;
            s1 += m1;
            s2 += m2;
            sd += d;
            break;
        }
        if rows >= 200 {
            break;
        }
    }
    let n = rows as f64;
    println!("{rows} chairs: mean error original {:.3}, cut {:.3}, restored {:.3}; new leg off by {:.3} of the diagonal", s0 / n, s1 / n, s2 / n, sd / n);
    Ok(())
}
