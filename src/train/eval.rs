//! Held-out evaluation: box reconstruction, codebook usage, whether the VQ error separates
//! clean from noisy substructures (ROC AUC), denoising gain and synthesis part counts.

use rand::Rng;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::data::Tree;
use super::noise::{self, NoiseConfig};
use crate::error::Result;
use crate::model::{Model, Snap, TreeRef};
use crate::structure::NodeId;

/// The numbers of one held-out evaluation ([`evaluate`]); the CLI writes it as `eval.json`.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct EvalReport {
    /// Test shapes evaluated.
    pub shapes: usize,
    /// Mean squared L2 distance of the 12 box numbers, whole test shapes, outer codes snapped.
    pub box_error_snapped: f64,
    /// The same without snapping.
    pub box_error_raw: f64,
    /// Mean distance between true and decoded box centers, snapped (shape units).
    pub center_error_snapped: f64,
    /// Codebook entries used by the test shapes' internal nodes, and their perplexity.
    pub codes_used: usize,
    /// Entries of the model's codebook.
    pub codebook_size: usize,
    /// Perplexity of those assignments (exp of their entropy).
    pub perplexity: f64,
    /// Substructures scored, clean and noisy each.
    pub substructures: usize,
    /// ROC AUC of E_VQ at the substructure root separating noisy (positive) from clean.
    pub auc_root: f64,
    /// ROC AUC of the mean E_VQ over the substructure's internal nodes.
    pub auc_mean: f64,
    /// Mean root E_VQ of the clean substructures.
    pub mean_vq_clean: f64,
    /// Mean root E_VQ of the noisy substructures.
    pub mean_vq_noisy: f64,
    /// ROC AUC of the reconstruction residual at the substructure root (mean squared box move
    /// of one adjustment pass): the plausibility score of models without a codebook prior.
    #[serde(default)]
    pub auc_residual: Option<f64>,
    /// Mean root residual of the clean substructures (`None` in reports of older releases).
    #[serde(default)]
    pub mean_residual_clean: Option<f64>,
    /// Mean root residual of the noisy substructures (`None` in reports of older releases).
    #[serde(default)]
    pub mean_residual_noisy: Option<f64>,
    /// Box error of the noisy substructures before and after adjustment (snapped).
    pub denoise_error_before: f64,
    /// Box error of the noisy substructures after adjustment.
    pub denoise_error_after: f64,
    /// Box error of noisy whole test shapes (full noise level) before and after one
    /// adjustment (snapped when the model has a codebook prior): the task a global model is
    /// trained for.
    #[serde(default)]
    pub denoise_whole_before: Option<f64>,
    /// Box error of the noisy whole shapes after adjustment (`None` in older reports).
    #[serde(default)]
    pub denoise_whole_after: Option<f64>,
    /// Share of corrupted substructures whose re-synthesis has the clean part count.
    pub synth_count_accuracy: f64,
    /// Corrupted substructures re-synthesised: at most one per test shape, none for the global
    /// baseline (which has no synthesis decoder).
    pub synth_cases: usize,
}

/// Mann-Whitney ROC AUC of `pos` scoring above `neg` (ties count half).
pub fn roc_auc(neg: &[f64], pos: &[f64]) -> f64 {
    if neg.is_empty() || pos.is_empty() {
        return f64::NAN;
    }
    let mut all: Vec<(f64, bool)> = neg
        .iter()
        .map(|&v| (v, false))
        .chain(pos.iter().map(|&v| (v, true)))
        .collect();
    all.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut rank_sum = 0.0;
    let mut i = 0;
    while i < all.len() {
        let mut j = i;
        while j + 1 < all.len() && all[j + 1].0 == all[i].0 {
            j += 1;
        }
        let avg = (i + j) as f64 / 2.0 + 1.0;
        for k in &all[i..=j] {
            if k.1 {
                rank_sum += avg;
            }
        }
        i = j + 1;
    }
    let np = pos.len() as f64;
    let nn = neg.len() as f64;
    (rank_sum - np * (np + 1.0) / 2.0) / (np * nn)
}

fn box_error(a: &[crate::geom::Obb], b: &[crate::geom::Obb]) -> (f64, f64) {
    let mut e = 0.0;
    let mut c = 0.0;
    for (x, y) in a.iter().zip(b) {
        let (p, q) = (x.to_params(), y.to_params());
        e += p.iter().zip(&q).map(|(u, v)| (u - v).powi(2)).sum::<f64>();
        c += (x.center - y.center).norm();
    }
    let n = a.len().max(1) as f64;
    (e / n, c / n)
}

fn chunks<T>(v: &[T], n: usize) -> impl Iterator<Item = &[T]> {
    v.chunks(n.max(1))
}

/// The adjustment noise floor of a model (see [`crate::model::ModelConfig::adjust_floor`]):
/// the `quantile` of the per-shape mean corner move of one adjustment pass (parents snapped)
/// over `trees`, each shape's moves relative to its diagonal.
pub fn adjustment_floor(model: &Model, trees: &[Tree], quantile: f64) -> Result<f64> {
    let mut per_shape = Vec::with_capacity(trees.len());
    for c in chunks(trees, 64) {
        let refs: Vec<TreeRef> = c.iter().map(Tree::as_ref).collect();
        let adjusted = model.adjust(&refs, true)?;
        for (t, a) in c.iter().zip(&adjusted) {
            let leaves = t.hierarchy.leaf_parts(t.hierarchy.root);
            if leaves.is_empty() {
                continue;
            }
            let diag = crate::geom::contact::shape_diagonal(&t.boxes).max(1e-12);
            let moved: f64 = leaves
                .iter()
                .map(|&p| t.boxes[p].corner_distance(&a.boxes[p]))
                .sum::<f64>()
                / leaves.len() as f64
                / diag;
            per_shape.push(moved);
        }
    }
    if per_shape.is_empty() {
        return Err(crate::error::Error::invalid(
            "calibration",
            "no shapes to measure",
        ));
    }
    per_shape.sort_by(f64::total_cmp);
    let q = quantile.clamp(0.0, 1.0);
    Ok(per_shape[((per_shape.len() - 1) as f64 * q).round() as usize])
}

/// Evaluates `model` on held-out trees. `per_shape` substructures are drawn per shape with
/// the evaluation seed; noise is `noise_cfg` at full level.
pub fn evaluate(
    model: &Model,
    tests: &[Tree],
    noise_cfg: &NoiseConfig,
    per_shape: usize,
    seed: u64,
) -> Result<EvalReport> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5eed_e7a1);
    let batch = 64;
    // Whole-shape reconstruction and codebook usage.
    let (mut es, mut er, mut cs, mut n) = (0.0, 0.0, 0.0, 0usize);
    let mut assigned = Vec::new();
    for c in chunks(tests, batch) {
        let refs: Vec<TreeRef> = c.iter().map(Tree::as_ref).collect();
        let snapped = model.adjust(&refs, true)?;
        let raw = model.adjust(&refs, false)?;
        for ((t, s), r) in c.iter().zip(&snapped).zip(&raw) {
            let leaves = t.hierarchy.leaf_parts(t.hierarchy.root);
            let pick = |bs: &[crate::geom::Obb]| leaves.iter().map(|&p| bs[p]).collect::<Vec<_>>();
            let truth = pick(&t.boxes);
            let (a, ca) = box_error(&truth, &pick(&s.boxes));
            let (b, _) = box_error(&truth, &pick(&r.boxes));
            let w = leaves.len();
            es += a * w as f64;
            er += b * w as f64;
            cs += ca * w as f64;
            n += w;
        }
        let plan = model.plan(&refs)?;
        let f = model.forward(&plan, Snap::Hard, false, true)?;
        if let Some((idx, _)) = &f.snapped {
            let v: Vec<u32> = idx.to_vec1().map_err(crate::model::params::ce("eval"))?;
            assigned.extend(v);
        }
    }
    let usage = model.codebook().usage(&assigned);

    // Clean vs noisy substructures.
    let mut clean = Vec::new();
    let mut noisy = Vec::new();
    for t in tests {
        let counts = t.leaf_counts();
        let cands: Vec<NodeId> = t
            .internal_nodes()
            .into_iter()
            .filter(|&i| counts[i] >= 2)
            .collect();
        if cands.is_empty() {
            continue;
        }
        let scale = noise::scale_of(&t.boxes);
        for _ in 0..per_shape {
            let s = t.subtree(cands[rng.random_range(0..cands.len())]);
            let z = noise::noisy(&s, noise_cfg, 1.0, scale, &mut rng);
            clean.push(s);
            noisy.push(z);
        }
    }
    let score = |trees: &[Tree]| -> Result<(Vec<f64>, Vec<f64>)> {
        let (mut root, mut mean) = (Vec::new(), Vec::new());
        for c in chunks(trees, batch) {
            let refs: Vec<TreeRef> = c.iter().map(Tree::as_ref).collect();
            root.extend(model.root_vq_errors(&refs)?);
            let all = model.vq_errors_forest(&refs)?;
            for (t, e) in c.iter().zip(all) {
                let ids = t.internal_nodes();
                mean.push(ids.iter().map(|&i| e[i]).sum::<f64>() / ids.len().max(1) as f64);
            }
        }
        Ok((root, mean))
    };
    let (cr, cm) = score(&clean)?;
    let (nr, nm) = score(&noisy)?;
    let avg = |v: &[f64]| v.iter().sum::<f64>() / v.len().max(1) as f64;
    let residual = |trees: &[Tree]| -> Result<Vec<f64>> {
        let mut out = Vec::with_capacity(trees.len());
        for c in chunks(trees, batch) {
            let refs: Vec<TreeRef> = c.iter().map(Tree::as_ref).collect();
            for (t, r) in c.iter().zip(model.residuals_forest(&refs)?) {
                out.push(r[t.hierarchy.root]);
            }
        }
        Ok(out)
    };
    let (rc, rn) = (residual(&clean)?, residual(&noisy)?);

    // Denoising gain.
    let (mut before, mut after, mut m) = (0.0, 0.0, 0usize);
    for (cc, nc) in chunks(&clean, batch).zip(chunks(&noisy, batch)) {
        let refs: Vec<TreeRef> = nc.iter().map(Tree::as_ref).collect();
        let adj = model.adjust(&refs, true)?;
        for ((c, z), a) in cc.iter().zip(nc).zip(&adj) {
            let (b0, _) = box_error(&c.boxes, &z.boxes);
            let (b1, _) = box_error(&c.boxes, &a.boxes);
            before += b0 * c.boxes.len() as f64;
            after += b1 * c.boxes.len() as f64;
            m += c.boxes.len();
        }
    }

    // Synthesis: part counts of re-synthesised corrupted substructures.
    let (mut right, mut cases) = (0usize, 0usize);
    let mut inputs = Vec::new();
    let mut nodes = Vec::new();
    let mut want = Vec::new();
    // The global baseline has no synthesis decoder.
    let synth_tests = if model.config.ablations.global {
        &[][..]
    } else {
        tests
    };
    for t in synth_tests {
        let counts = t.leaf_counts();
        let cands: Vec<NodeId> = t
            .internal_nodes()
            .into_iter()
            .filter(|&i| (2..=12).contains(&counts[i]))
            .collect();
        if cands.is_empty() {
            continue;
        }
        let top = cands[rng.random_range(0..cands.len())];
        let c = if rng.random_bool(0.5) {
            noise::remove_part(t, top, &mut rng)
        } else {
            noise::duplicate_part(t, top, &mut rng)
        };
        if let Some((inp, node)) = c {
            inputs.push(inp);
            nodes.push(node);
            want.push(counts[top]);
        }
    }
    for ((ic, nc), wc) in chunks(&inputs, batch)
        .zip(chunks(&nodes, batch))
        .zip(chunks(&want, batch))
    {
        let refs: Vec<TreeRef> = ic.iter().map(Tree::as_ref).collect();
        let codes = model.synthesis_codes(&refs, nc)?;
        for (s, &w) in model.synthesize(&codes)?.iter().zip(wc) {
            cases += 1;
            if s.hierarchy.leaf_parts(s.hierarchy.root).len() == w {
                right += 1;
            }
        }
    }

    // Whole-shape denoising, from its own stream so the numbers above stay comparable.
    let mut wrng = ChaCha8Rng::seed_from_u64(seed ^ 0x0001_e5a1);
    let (mut wb, mut wa, mut wn) = (0.0, 0.0, 0usize);
    let noisy_whole: Vec<Tree> = tests
        .iter()
        .map(|t| noise::noisy(t, noise_cfg, 1.0, noise::scale_of(&t.boxes), &mut wrng))
        .collect();
    for (cc, nc) in chunks(tests, batch).zip(chunks(&noisy_whole, batch)) {
        let refs: Vec<TreeRef> = nc.iter().map(Tree::as_ref).collect();
        let adj = model.adjust(&refs, true)?;
        for ((c, z), a) in cc.iter().zip(nc).zip(&adj) {
            let leaves = c.hierarchy.leaf_parts(c.hierarchy.root);
            let pick = |bs: &[crate::geom::Obb]| leaves.iter().map(|&p| bs[p]).collect::<Vec<_>>();
            let truth = pick(&c.boxes);
            wb += box_error(&truth, &pick(&z.boxes)).0 * leaves.len() as f64;
            wa += box_error(&truth, &pick(&a.boxes)).0 * leaves.len() as f64;
            wn += leaves.len();
        }
    }

    Ok(EvalReport {
        shapes: tests.len(),
        box_error_snapped: es / n.max(1) as f64,
        box_error_raw: er / n.max(1) as f64,
        center_error_snapped: cs / n.max(1) as f64,
        codes_used: usage.used,
        codebook_size: model.config.codebook,
        perplexity: usage.perplexity,
        substructures: clean.len(),
        auc_root: roc_auc(&cr, &nr),
        auc_mean: roc_auc(&cm, &nm),
        mean_vq_clean: avg(&cr),
        mean_vq_noisy: avg(&nr),
        auc_residual: Some(roc_auc(&rc, &rn)),
        mean_residual_clean: Some(avg(&rc)),
        mean_residual_noisy: Some(avg(&rn)),
        denoise_error_before: before / m.max(1) as f64,
        denoise_error_after: after / m.max(1) as f64,
        denoise_whole_before: Some(wb / wn.max(1) as f64),
        denoise_whole_after: Some(wa / wn.max(1) as f64),
        synth_count_accuracy: right as f64 / cases.max(1) as f64,
        synth_cases: cases,
    })
}
