//! Where do parts added to merges missing their lowest part land? For StructMerge trials
//! (noise 0.05, distance 0.2, lowest part left out), composed at eta_T 0.7, compares the added
//! box nearest the missing truth part with it (corner distance over the diagonal), against how
//! far the kept parts end from their own truth.
//! `cargo run --release --example added_probe -- <dataset> <model>`; env DECODE=1 adds decoded
//! candidates, NOEDITS=1 turns structural edits off, SETTLE=1 composes exactly first, NOISE=x
//! sets the box noise.
use scores::bench::merge::{prepare, Flex, Pick, Setting};
use scores::bench::structmerge::{box_error, partitions};
use scores::compose::optimize::{compose, ComposeOptions};
use scores::io::dataset::{DatasetIndex, Split};
use scores::model::Model;
fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let data = std::path::PathBuf::from(&args[1]);
    let model = Model::load(&args[2])?;
    let index = DatasetIndex::load(&data)?;
    let mut shapes = index.load_shapes(&data, Some(Split::Test))?;
    shapes.retain(|s| s.parts.len() >= 3);
    shapes.truncate(100);
    let opts = ComposeOptions {
        eta_threshold: 0.7,
        synthesis_candidates: if std::env::var("DECODE").is_ok() { 4 } else { 0 },
        structural_edits: std::env::var("NOEDITS").is_err(),
        keep_history: true,
        ..Default::default()
    };
    let (mut n, mut e_added, mut e_near, mut e_first) = (0, 0.0, 0.0, 0.0);
    let mut close = 0;
    let mut ds = Vec::new();
    let mut present_d: Vec<f64> = Vec::new();
    let mut dcs: Vec<f64> = Vec::new();
    let mut kept_c: Vec<f64> = Vec::new();
    let (mut scales, mut sim_added, mut sim_kept) = (Vec::new(), Vec::new(), Vec::new());
    let (mut glob_added, mut glob_kept, mut loc_added, mut loc_kept) =
        (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    for s in &shapes {
        for case in partitions(&s.id, s.parts.len(), 0).into_iter().take(2) {
            let p = prepare(
                s,
                &case,
                &Setting {
                    noise: std::env::var("NOISE")
                        .ok()
                        .and_then(|v| v.parse().ok())
                        .unwrap_or(0.05),
                    distance: 0.2,
                    flex: Flex::Missing(Pick::Lowest),
                },
                0,
            )?;
            let c = if std::env::var("SETTLE").is_ok() {
                let first = compose(
                    &model,
                    &p.input,
                    &ComposeOptions {
                        eta_threshold: 1.0,
                        ..opts.clone()
                    },
                )?;
                compose(&model, &first.shape, &opts)?
            } else {
                compose(&model, &p.input, &opts)?
            };
            if c.added.is_empty() {
                continue;
            }
            let truth: Vec<_> = p.truth.placed_boxes().iter().map(|b| b.obb).collect();
            // The missing truth part: the truth part no input part stands for.
            let missing = p.missing_parts()[0];
            let mt = p.truth.parts[missing].obb;
            let added = c
                .added
                .iter()
                .map(|&i| c.shape.parts[i].obb)
                .min_by(|a, b| a.corner_distance(&mt).total_cmp(&b.corner_distance(&mt)))
                .unwrap();
            let out: Vec<_> = c
                .shape
                .placed_boxes()
                .iter()
                .map(|b| b.obb)
                .filter(|b| *b != added)
                .collect();
            let near = out.iter().map(|o| box_error(o, &mt)).fold(f64::MAX, f64::min);
            // The added box in the iteration it was added.
            let first = c
                .history
                .iter()
                .find_map(|h| h.parts.iter().find(|q| q.provenance.is_none()).map(|q| q.obb))
                .unwrap();
            n += 1;
            e_added += box_error(&added, &mt);
            e_near += near;
            e_first += box_error(&first, &mt);
            let d = added.corner_distance(&mt) / p.truth.diagonal();
            if d < 0.15 {
                close += 1;
            }
            if std::env::var("DETAIL").is_ok() && n <= 8 {
                let c3 = |b: &scores::geom::Obb| {
                    format!("({:.2},{:.2},{:.2})", b.center.x, b.center.y, b.center.z)
                };
                println!("== {} missing t{} {}", s.id, missing, c3(&mt));
                for (t, tp) in p.truth.parts.iter().enumerate() {
                    let out = c
                        .shape
                        .parts
                        .iter()
                        .find(|q| q.provenance.as_ref().and_then(|v| p.truth_part(v)) == Some(t));
                    let inp = p
                        .input
                        .parts
                        .iter()
                        .find(|q| q.provenance.as_ref().and_then(|v| p.truth_part(v)) == Some(t));
                    println!(
                        "  t{t} truth {} input {} out {}",
                        c3(&tp.obb),
                        inp.map_or("-".into(), |q| c3(&q.obb)),
                        out.map_or("-".into(), |q| c3(&q.obb))
                    );
                }
                println!("  added {} (at first {}) {:?}", c3(&added), c3(&first), c.changes);
                println!(
                    "  energies {:.3} {}",
                    c.initial_energy,
                    c.log
                        .iter()
                        .map(|l| format!("{:.3}/{:.3}", l.energy_hierarchy, l.energy))
                        .collect::<Vec<_>>()
                        .join(" ")
                );
                for (k, h) in c.history.iter().enumerate().take(4) {
                    println!(
                        "  iter {k}: {}",
                        h.parts.iter().map(|q| c3(&q.obb)).collect::<Vec<_>>().join(" ")
                    );
                }
            }
            if n <= 6 {
                let c3 = |b: &scores::geom::Obb| {
                    format!("({:.2},{:.2},{:.2})", b.center.x, b.center.y, b.center.z)
                };
                let nearest_truth = truth
                    .iter()
                    .min_by(|a, b| added.corner_distance(a).total_cmp(&added.corner_distance(b)))
                    .unwrap();
                println!(
                    "{}: added {} l {:?} | missing {} | nearest truth {} | changes {:?}",
                    s.id,
                    c3(&added),
                    added
                        .lengths
                        .iter()
                        .map(|x| (x * 100.0).round() / 100.0)
                        .collect::<Vec<_>>(),
                    c3(&mt),
                    c3(nearest_truth),
                    c.changes
                );
            }
            ds.push(d);
            let dc = (added.center - mt.center).norm() / p.truth.diagonal();
            dcs.push(dc);
            for q in &c.shape.parts {
                if let Some(t) = q.provenance.as_ref().and_then(|v| p.truth_part(v)) {
                    kept_c.push((q.obb.center - p.truth.parts[t].obb.center).norm() / p.truth.diagonal());
                }
            }
            for q in &c.shape.parts {
                if let Some(t) = q.provenance.as_ref().and_then(|v| p.truth_part(v)) {
                    present_d.push(q.obb.corner_distance(&p.truth.parts[t].obb) / p.truth.diagonal());
                }
            }
            // Placement against the composed shape itself: the truth moved by the kept parts'
            // mean offset (global), or by the mean offset of the missing part's three nearest
            // kept parts (local); kept parts measured the same way, leaving themselves out.
            let kept: Vec<(nalgebra::Vector3<f64>, nalgebra::Vector3<f64>)> = c
                .shape
                .parts
                .iter()
                .filter_map(|q| {
                    q.provenance
                        .as_ref()
                        .and_then(|v| p.truth_part(v))
                        .map(|t| (p.truth.parts[t].obb.center, q.obb.center))
                })
                .collect();
            let diag = p.truth.diagonal();
            let predict = |target: nalgebra::Vector3<f64>, skip: Option<usize>, k: usize| {
                let mut near: Vec<(f64, nalgebra::Vector3<f64>)> = kept
                    .iter()
                    .enumerate()
                    .filter(|(i, _)| Some(*i) != skip)
                    .map(|(_, (t, o))| ((t - target).norm(), o - t))
                    .collect();
                near.sort_by(|a, b| a.0.total_cmp(&b.0));
                let k = k.min(near.len());
                let off = near[..k].iter().map(|x| x.1).sum::<nalgebra::Vector3<f64>>() / k as f64;
                target + off
            };
            glob_added.push((added.center - predict(mt.center, None, usize::MAX)).norm() / diag);
            loc_added.push((added.center - predict(mt.center, None, 3)).norm() / diag);
            // Similarity frame: the truth scaled and moved to fit the kept parts' centres.
            let nk = kept.len() as f64;
            let tbar = kept.iter().map(|x| x.0).sum::<nalgebra::Vector3<f64>>() / nk;
            let obar = kept.iter().map(|x| x.1).sum::<nalgebra::Vector3<f64>>() / nk;
            let sc = kept.iter().map(|(t, o)| (o - obar).dot(&(t - tbar))).sum::<f64>()
                / kept
                    .iter()
                    .map(|(t, _)| (t - tbar).norm_squared())
                    .sum::<f64>()
                    .max(1e-12);
            scales.push(sc);
            sim_added.push((added.center - (obar + (mt.center - tbar) * sc)).norm() / diag);
            for (t, o) in &kept {
                sim_kept.push((o - (obar + (t - tbar) * sc)).norm() / diag);
            }
            for (i, (t, o)) in kept.iter().enumerate() {
                glob_kept.push((o - predict(*t, Some(i), usize::MAX)).norm() / diag);
                loc_kept.push((o - predict(*t, Some(i), 3)).norm() / diag);
            }
            let _ = truth;
        }
    }
    ds.sort_by(f64::total_cmp);
    dcs.sort_by(f64::total_cmp);
    kept_c.sort_by(f64::total_cmp);
    let q = |v: &[f64], f: f64| v[((v.len() - 1) as f64 * f) as usize];
    println!(
        "centre distance: added {:.3} {:.3} {:.3}, kept {:.3} {:.3} {:.3}; added within kept q75: {}/{}",
        q(&dcs, 0.25),
        q(&dcs, 0.5),
        q(&dcs, 0.75),
        q(&kept_c, 0.25),
        q(&kept_c, 0.5),
        q(&kept_c, 0.75),
        dcs.iter().filter(|&&d| d <= q(&kept_c, 0.75)).count(),
        dcs.len()
    );
    for (name, a, k) in [
        ("global", &mut glob_added, &mut glob_kept),
        ("local", &mut loc_added, &mut loc_kept),
        ("similarity", &mut sim_added, &mut sim_kept),
    ] {
        a.sort_by(f64::total_cmp);
        k.sort_by(f64::total_cmp);
        println!(
            "{name} frame: added {:.3} {:.3} {:.3}, kept {:.3} {:.3} {:.3}; added within kept q75: {}/{}",
            q(a, 0.25),
            q(a, 0.5),
            q(a, 0.75),
            q(k, 0.25),
            q(k, 0.5),
            q(k, 0.75),
            a.iter().filter(|&&d| d <= q(k, 0.75)).count(),
            a.len()
        );
    }
    scales.sort_by(f64::total_cmp);
    println!(
        "scale of the output against the truth: {:.3} {:.3} {:.3}",
        q(&scales, 0.25),
        q(&scales, 0.5),
        q(&scales, 0.75)
    );
    present_d.sort_by(f64::total_cmp);
    let m = present_d.len();
    println!(
        "kept parts' distance to their truth: quartiles {:.2} {:.2} {:.2}",
        present_d[m / 4],
        present_d[m / 2],
        present_d[3 * m / 4]
    );
    println!("added box within 0.15 diagonal (corner distance) of the missing one: {close}/{n}; distance quartiles {:.2} {:.2} {:.2}", ds[n / 4], ds[n / 2], ds[3 * n / 4]);
    println!("{n} trials with one added part: its error {:.3} (when added {:.3}); nearest other box would be charged {:.3}", e_added / n as f64, e_first / n as f64, e_near / n as f64);
    Ok(())
}
