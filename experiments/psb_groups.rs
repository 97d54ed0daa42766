//! Which PSB models have their leg set (chairs, tables) or wing pair (airplanes) under one
//! symmetry node, with the builder's symmetry between substructures (`nested`, the default)
//! and without it (`flat`, the builder before nesting), plus an experiment: nested, on boxes
//! whose arbitrary twist about a leg's long axis is fixed first. There are no part labels, so
//! legs and wings are identified geometrically:
//!
//! - Up (chairs, tables): for each of the six directions +-x, +-y, +-z, the floor is the lowest
//!   mesh point of all parts; a part touches it when one of its mesh vertices is within 2% of
//!   the extent along that axis. The contact patch of a part is the 2D bounding rectangle of
//!   its touching vertices. A floor is *sparse* when the patches cover at most 5% of the
//!   shape's bounding rectangle in that plane (legs, not a table top or a chair side) and has
//!   at least 2 separate contacts (touching parts whose boxes touch count once, so a leg cut
//!   into stacked segments lying on a side is one contact). Up = the sparse floor with the most
//!   contacts, ties to the sparser one. Legs = the parts touching that floor. No sparse floor:
//!   no leg set ("-").
//! - Wings (airplanes): the mirror plane is the axis-aligned plane through the bounds centre
//!   that maps the part boxes best onto each other (mean corner distance of each mirrored box
//!   to its nearest box). Wings = the pair of parts on opposite sides of it whose mirrored
//!   boxes match within 5% of the shape diagonal (looser than the builder's 2%), with the
//!   largest box volume.
//!
//! A set is under ONE node when some symmetry node's parts contain all of it (ONE+k: and k
//! other parts); otherwise "split (n nodes)": n outermost symmetry nodes hold some of it.
//! `DEBUG=1` prints the mirror scores and every floor's touching parts / contacts / ratio.
//!
//! `cargo run --release --example psb_groups -- /tmp/psb-nested`

use anyhow::{Context, Result};
use scores::geom::contact::boxes_touch;
use scores::geom::{Obb, Symmetry, Vec3};
use scores::io::dataset::DatasetIndex;
use scores::io::obj::read_obj;
use scores::structure::builder::{build_hierarchy, BuildOptions};
use scores::structure::{Hierarchy, Node, Shape};
use std::path::PathBuf;

fn mirror(axis: usize, at: f64) -> Symmetry {
    let mut normal = Vec3::zeros();
    normal[axis] = 1.0;
    let mut point = Vec3::zeros();
    point[axis] = at;
    Symmetry::Reflect { normal, point }
}

/// (axis, plane offset, score) of the best axis-aligned mirror plane through the bounds centre.
fn mirror_axis(boxes: &[Obb], lo: Vec3, hi: Vec3) -> (usize, f64, [f64; 3]) {
    let diag = (hi - lo).norm();
    let mut scores = [0.0; 3];
    for (a, score) in scores.iter_mut().enumerate() {
        let m = mirror(a, (lo[a] + hi[a]) / 2.0);
        *score = boxes
            .iter()
            .map(|b| {
                let img = m.apply(b, 1);
                boxes
                    .iter()
                    .map(|c| img.corner_distance(c))
                    .fold(f64::MAX, f64::min)
            })
            .sum::<f64>()
            / boxes.len() as f64
            / diag;
    }
    let a = (0..3).min_by(|&x, &y| scores[x].total_cmp(&scores[y])).unwrap();
    (a, (lo[a] + hi[a]) / 2.0, scores)
}

/// The same box with its twist about a distinct axis fixed, when its other two lengths are
/// within 15% of each other (a leg of square or round section, whose fitted twist is
/// arbitrary): one of the two equal axes is turned towards the world axis most
/// perpendicular to the distinct one. The solid changes only by the section's asymmetry.
fn canonical_twist(b: &Obb) -> Obb {
    let l = b.lengths;
    let pairs = [(0, 1, 2), (1, 2, 0), (0, 2, 1)];
    let Some(&(i, j, k)) = pairs
        .iter()
        .filter(|(i, j, _)| (l[*i] - l[*j]).abs() <= 0.15 * l[*i].max(l[*j]))
        .min_by(|x, y| {
            let r = |p: &(usize, usize, usize)| (l[p.0] - l[p.1]).abs() / l[p.0].max(l[p.1]);
            r(x).total_cmp(&r(y))
        })
    else {
        return *b;
    };
    let ak = b.axes[k];
    let proj = |e: Vec3| e - ak * ak.dot(&e);
    let e = [Vec3::x(), Vec3::y(), Vec3::z()]
        .into_iter()
        .max_by(|x, y| proj(*x).norm().total_cmp(&proj(*y).norm()))
        .unwrap();
    let mut axes = b.axes;
    axes[i] = proj(e).normalize();
    axes[j] = ak.cross(&axes[i]);
    if axes[0].cross(&axes[1]).dot(&axes[2]) < 0.0 {
        axes[j] = -axes[j];
    }
    Obb::from_frame(b.center, l, axes[0], axes[1])
}

/// How the hierarchy holds `set`: the smallest symmetry node whose parts include all of it.
fn status(h: &Hierarchy, set: &[usize]) -> String {
    if set.len() < 2 {
        return "-".into();
    }
    let best = (0..h.nodes.len())
        .filter(|&id| matches!(h.nodes[id], Node::Sym { .. }))
        .map(|id| (h.all_parts(id), id))
        .filter(|(parts, _)| set.iter().all(|p| parts.contains(p)))
        .min_by_key(|(parts, id)| (parts.len(), *id));
    match best {
        Some((parts, id)) if parts.len() == set.len() => format!("ONE ({})", describe(h, id)),
        Some((parts, id)) => format!("ONE+{} ({})", parts.len() - set.len(), describe(h, id)),
        None => {
            // How many symmetry nodes hold some of it (outermost ones).
            let parents = h.parents();
            let holders = (0..h.nodes.len())
                .filter(|&id| matches!(h.nodes[id], Node::Sym { .. }))
                .filter(|&id| {
                    let mut up = parents[id];
                    while let Some(p) = up {
                        if matches!(h.nodes[p], Node::Sym { .. }) {
                            return false;
                        }
                        up = parents[p];
                    }
                    h.all_parts(id).iter().any(|p| set.contains(p))
                })
                .count();
            format!("split ({holders} nodes)")
        }
    }
}

/// `reflect(reflect)`-style nesting of a symmetry node.
fn describe(h: &Hierarchy, id: usize) -> String {
    match &h.nodes[id] {
        Node::Sym { child, symmetry, .. } => {
            let k = match symmetry {
                Symmetry::Reflect { .. } => "R".to_string(),
                Symmetry::Rotate { count, .. } => format!("Rot{count}"),
                Symmetry::Translate { count, .. } => format!("T{count}"),
            };
            match &h.nodes[*child] {
                Node::Leaf { .. } => k,
                Node::Sym { .. } => format!("{k}({})", describe(h, *child)),
                Node::Adj { .. } => format!("{k}(adj)"),
            }
        }
        _ => "-".into(),
    }
}

/// All symmetry nodes as `kind[parts]`, outermost first.
fn groups(h: &Hierarchy) -> String {
    let mut out: Vec<String> = Vec::new();
    let mut order = h.post_order();
    order.reverse();
    let parents = h.parents();
    for id in order {
        if !matches!(h.nodes[id], Node::Sym { .. }) {
            continue;
        }
        if parents[id].is_some_and(|p| matches!(h.nodes[p], Node::Sym { .. })) {
            continue; // shown inside its parent
        }
        let mut p = h.all_parts(id);
        p.sort_unstable();
        let p: Vec<String> = p.iter().map(|x| x.to_string()).collect();
        out.push(format!("{}[{}]", describe(h, id), p.join(",")));
    }
    out.join(" ")
}

fn main() -> Result<()> {
    let dir = PathBuf::from(
        std::env::args()
            .nth(1)
            .unwrap_or_else(|| "/tmp/psb-nested".into()),
    );
    let index = DatasetIndex::load(&dir)?;
    let mut shapes: Vec<Shape> = index.load_shapes(&dir, None)?;
    shapes.sort_by_key(|s| s.id.parse::<u32>().unwrap_or(0));
    let flat = BuildOptions {
        nested: false,
        ..BuildOptions::default()
    };
    let mut tally: std::collections::BTreeMap<(String, &str), usize> = Default::default();
    println!("| model | cat | parts | mirror | up | legs / wings | nested | flat (before) | nested, twist fixed | symmetry nodes (nested build) |");
    println!("|---|---|---|---|---|---|---|---|---|---|");
    for s in &shapes {
        let cat = s.category.clone().unwrap_or_default();
        let boxes = s.boxes();
        let h = s.hierarchy.as_ref().context("no hierarchy")?;
        // The stored tree is what the builder makes now.
        assert_eq!(h, &build_hierarchy(&boxes, &BuildOptions::default()), "{}", s.id);
        let (lo, hi) = s.bounds();
        let (ma, mat, mscores) = mirror_axis(&boxes, lo, hi);
        if std::env::var("DEBUG").is_ok() {
            eprintln!("{} mirror scores {:.3?}", s.id, mscores);
        }
        let axis = ["x", "y", "z"];
        let (set, up) = if cat == "airplane" {
            let m = mirror(ma, mat);
            let diag = (hi - lo).norm();
            let mut best: Option<(f64, usize, usize)> = None;
            for i in 0..boxes.len() {
                for j in i + 1..boxes.len() {
                    let (ci, cj) = (boxes[i].center[ma] - mat, boxes[j].center[ma] - mat);
                    if ci * cj >= 0.0 || m.apply(&boxes[i], 1).corner_distance(&boxes[j]) > 0.05 * diag {
                        continue;
                    }
                    let v = boxes[i].volume() + boxes[j].volume();
                    if best.is_none_or(|b| v > b.0) {
                        best = Some((v, i, j));
                    }
                }
            }
            (
                best.map(|(_, i, j)| vec![i, j]).unwrap_or_default(),
                "-".to_string(),
            )
        } else {
            // Mesh vertices of every part.
            let mut verts: Vec<Vec<Vec3>> = Vec::with_capacity(s.parts.len());
            for part in &s.parts {
                let path = dir.join("shapes").join(part.mesh.as_ref().context("mesh")?);
                verts.push(
                    read_obj(&path)?
                        .into_iter()
                        .flat_map(|g| g.mesh.positions)
                        .collect(),
                );
            }
            // Direction d: up is +axis (d even) or -axis (d odd); height = signed coordinate.
            let height = |v: &Vec3, d: usize| if d.is_multiple_of(2) { v[d / 2] } else { -v[d / 2] };
            let mut best: Option<(usize, f64, usize, Vec<usize>)> = None;
            let mut debug = Vec::new();
            for d in 0..6 {
                let a = d / 2;
                let (u, w) = ((a + 1) % 3, (a + 2) % 3);
                let floor = verts
                    .iter()
                    .flatten()
                    .map(|v| height(v, d))
                    .fold(f64::MAX, f64::min);
                let eps = 0.02 * (hi[a] - lo[a]);
                let mut touching = Vec::new();
                let mut patch = 0.0;
                for (k, vs) in verts.iter().enumerate() {
                    let near: Vec<&Vec3> = vs.iter().filter(|v| height(v, d) <= floor + eps).collect();
                    if near.is_empty() {
                        continue;
                    }
                    touching.push(k);
                    let span = |c: usize| {
                        let (mn, mx) = near
                            .iter()
                            .fold((f64::MAX, f64::MIN), |(mn, mx), v| (mn.min(v[c]), mx.max(v[c])));
                        mx - mn
                    };
                    patch += span(u) * span(w);
                }
                let ratio = patch / ((hi[u] - lo[u]) * (hi[w] - lo[w]));
                // Separate contacts: touching parts whose boxes touch count once (a leg cut
                // into segments lying on a side plane is one contact).
                let tol = 0.02 * (hi - lo).norm();
                let mut comp: Vec<usize> = (0..touching.len()).collect();
                for i in 0..touching.len() {
                    for j in 0..i {
                        if boxes_touch(&boxes[touching[i]], &boxes[touching[j]], tol) {
                            let (ci, cj) = (comp[i], comp[j]);
                            comp.iter_mut().filter(|c| **c == ci).for_each(|c| *c = cj);
                        }
                    }
                }
                comp.sort_unstable();
                comp.dedup();
                let contacts = comp.len();
                debug.push(format!(
                    "{}{}:{}/{contacts}/{ratio:.3}",
                    if d.is_multiple_of(2) { "+" } else { "-" },
                    axis[a],
                    touching.len()
                ));
                let sparse = ratio <= 0.05 && contacts >= 2;
                if sparse && best.as_ref().is_none_or(|b| (contacts, -ratio) > (b.0, -b.1)) {
                    best = Some((contacts, ratio, d, touching));
                }
            }
            if std::env::var("DEBUG").is_ok() {
                eprintln!("{} floors {}", s.id, debug.join(" "));
            }
            let (_, _, d, touching) = best.unwrap_or((0, 0.0, 2, Vec::new()));
            (
                touching,
                format!("{}{}", if d.is_multiple_of(2) { "+" } else { "-" }, axis[d / 2]),
            )
        };
        let nested = status(h, &set);
        let before = status(&build_hierarchy(&boxes, &flat), &set);
        let twisted: Vec<Obb> = boxes.iter().map(canonical_twist).collect();
        let fixed = status(&build_hierarchy(&twisted, &BuildOptions::default()), &set);
        let key = |st: &str| {
            if st.starts_with("ONE ") {
                "one"
            } else if st.starts_with("ONE+") {
                "one+"
            } else if st == "-" {
                "n/a"
            } else {
                "split"
            }
        };
        *tally.entry((cat.clone(), "models")).or_default() += 1;
        *tally.entry((cat.clone(), key(&nested))).or_default() += 1;
        *tally
            .entry((
                cat.clone(),
                match key(&fixed) {
                    "one" => "twist-fix:one",
                    "one+" => "twist-fix:one+",
                    "n/a" => "twist-fix:n/a",
                    _ => "twist-fix:split",
                },
            ))
            .or_default() += 1;
        let kb = match key(&before) {
            "one" => "before:one",
            "one+" => "before:one+",
            "n/a" => "before:n/a",
            _ => "before:split",
        };
        *tally.entry((cat.clone(), kb)).or_default() += 1;
        println!(
            "| {} | {} | {} | {} | {} | {:?} | {} | {} | {} | {} |",
            s.id,
            cat,
            s.parts.len(),
            axis[ma],
            up,
            set,
            nested,
            before,
            fixed,
            groups(h)
        );
    }
    println!();
    for ((cat, what), n) in &tally {
        println!("{cat:9} {what:13} {n}");
    }
    Ok(())
}
