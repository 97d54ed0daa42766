//! The global denoising autoencoder baseline and the No-VQ ablation as composition models.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use scores::compose::baseline::{load_composition_model, GlobalDae};
use scores::compose::optimize::{compose, ComposeOptions, CompositionModel};
use scores::compose::resample::NodeScorer;
use scores::model::{Ablations, Model, ModelConfig};
use scores::structure::{Part, Shape};
use scores::train::data::{refs, Tree};
use scores::train::synthetic::{random_forest, random_tree};
use scores::train::{self, fit_normalizer, losses, Stage, TrainConfig, TrainOptions};

fn small_config(trees: &[Tree], ablations: Ablations) -> ModelConfig {
    ModelConfig {
        feature: 16,
        hidden: 24,
        codebook: 16,
        ablations,
        normalizer: fit_normalizer(trees),
        ..ModelConfig::default()
    }
}

fn shape_of(t: &Tree) -> Shape {
    let parts = t.boxes.iter().map(|&b| Part::from_obb(b)).collect();
    let s = Shape::new("tree", parts, Some(t.hierarchy.clone()));
    s.validate().unwrap();
    s
}

/// A global baseline trained briefly the way `scores train --baseline global` trains it.
fn trained_global(trees: &[Tree]) -> (tempfile::TempDir, Model) {
    let dir = tempfile::tempdir().unwrap();
    let opts = TrainOptions {
        out: dir.path().to_path_buf(),
        model: small_config(trees, Ablations::global_dae()),
        train: TrainConfig {
            epochs: [3, 3, 0, 0],
            batch: 8,
            subtrees_per_shape: 0,
            whole_share: 1.0,
            ..TrainConfig::default()
        },
        stages: Stage::ALL.to_vec(),
        resume: false,
        force: false,
        progress: false,
        stop_after: None,
    };
    let out = train::train(&opts, trees).unwrap();
    assert!(out.complete);
    (dir, out.model)
}

#[test]
fn the_global_baseline_composes_without_changing_part_counts() {
    let trees = random_forest(24, 8, &mut ChaCha8Rng::seed_from_u64(6));
    let (dir, model) = trained_global(&trees);
    // Only a global model is accepted, and a folder is recognised as one.
    let full = Model::new(small_config(&trees, Ablations::default()), 1).unwrap();
    assert!(GlobalDae::new(full).is_err());
    let dae = GlobalDae::load(dir.path()).unwrap();
    assert!(load_composition_model(dir.path()).is_ok());

    let shape = shape_of(&trees[0]);
    let boxes = shape.boxes();
    let h = shape.hierarchy.clone().unwrap();
    // The energy is the reconstruction residual: the mean squared box move of one pass.
    let e = dae
        .node_errors(&boxes, std::slice::from_ref(&h))
        .unwrap()
        .remove(0);
    let adj = dae.adjust(&boxes, &h).unwrap();
    let leaves = h.leaf_parts(h.root);
    let moved: f64 = leaves
        .iter()
        .map(|&p| {
            let (a, b) = (boxes[p].to_params(), adj.boxes[p].unwrap().to_params());
            a.iter().zip(&b).map(|(u, v)| (u - v).powi(2)).sum::<f64>()
        })
        .sum::<f64>()
        / leaves.len() as f64;
    assert!(moved > 0.0);
    assert!(
        (e[h.root] - moved).abs() < 1e-9 * moved.max(1.0),
        "{} vs {moved}",
        e[h.root]
    );

    // It cannot re-synthesise: flexible composition is refused, exact composition runs.
    let flexible = ComposeOptions {
        iterations: 4,
        eta_threshold: 0.0,
        ..ComposeOptions::default()
    };
    let e = compose(&dae, &shape, &flexible).expect_err("no synthesis decoder");
    assert!(e.to_string().contains("eta_threshold = 1"), "{e}");
    let opts = GlobalDae::options(&flexible);
    let out = compose(&dae, &shape, &opts).unwrap();
    assert_eq!(out.shape.parts.len(), shape.parts.len());
    assert!(out.added.is_empty() && out.removed.is_empty());
    assert!(out.log.iter().all(|r| r.energy <= out.initial_energy + 1e-12));
    // The plain Model impl of a global model behaves the same way.
    let again = compose(&model, &shape, &opts).unwrap();
    assert_eq!(again.shape.boxes(), out.shape.boxes());
}

#[test]
fn no_vq_is_trained_and_scored_without_the_codebook_prior() {
    let trees = random_forest(16, 8, &mut ChaCha8Rng::seed_from_u64(7));
    let r = refs(&trees);
    let tc = TrainConfig::default();
    let commit = vec![true; r.len()];
    let novq = Model::new(
        small_config(
            &trees,
            Ablations {
                no_vq: true,
                ..Ablations::default()
            },
        ),
        1,
    )
    .unwrap();
    let full = Model::new(small_config(&trees, Ablations::default()), 1).unwrap();
    let a = losses::reconstruction(&novq, &r, &r, &commit, true, &tc).unwrap();
    let b = losses::reconstruction(&full, &r, &r, &commit, true, &tc).unwrap();
    assert_eq!(a.terms.contrast, 0.0);
    assert_eq!(a.terms.commit, 0.0);
    assert!(b.terms.contrast > 0.0 && b.terms.commit > 0.0);

    // Composition scores a No-VQ model by residuals, SCORES by VQ errors.
    let t = &trees[0];
    let hs = std::slice::from_ref(&t.hierarchy);
    let canon = scores::model::canonical_boxes(&t.boxes);
    assert_eq!(
        novq.node_errors(&t.boxes, hs).unwrap(),
        novq.residuals(&canon, hs).unwrap()
    );
    let canon = scores::model::canonical_boxes(&t.boxes);
    assert_eq!(
        full.node_errors(&t.boxes, hs).unwrap(),
        full.vq_errors(&canon, hs).unwrap()
    );
}

#[test]
fn the_committed_baseline_and_ablations_load() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("models");
    let dae = root.join("baselines/global-dae");
    assert!(
        dae.join("model.safetensors").exists(),
        "no committed baseline at {}",
        dae.display()
    );
    let g = GlobalDae::load(&dae).unwrap();
    assert_eq!(g.model.config.ablations, Ablations::global_dae());
    for (name, want) in [
        (
            "no-sibling-inner",
            Ablations {
                no_sibling_inner: true,
                ..Ablations::default()
            },
        ),
        (
            "concat-parent-inner",
            Ablations {
                concat_parent_inner: true,
                ..Ablations::default()
            },
        ),
        (
            "no-leaf-inner",
            Ablations {
                no_leaf_inner: true,
                ..Ablations::default()
            },
        ),
        (
            "no-vq",
            Ablations {
                no_vq: true,
                ..Ablations::default()
            },
        ),
    ] {
        let m = Model::load(root.join("ablations").join(name)).unwrap();
        assert_eq!(m.config.ablations, want, "{name}");
    }
    // A global model has no synthesis decoder, however it is called.
    let t = random_tree(6, &mut ChaCha8Rng::seed_from_u64(8));
    let node = t.internal_nodes()[0];
    assert!(CompositionModel::synthesize(&g.model, &t.boxes, &t.hierarchy, node).is_err());
    assert!(g.synthesize(&t.boxes, &t.hierarchy, node).is_err());
}
