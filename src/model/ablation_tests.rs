//! The ablation switches change the network the way the paper describes: what each decoder
//! reads is checked by tampering with the inputs it must not see.

use candle_core::Tensor;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use super::fold::{decode_outer, encode};
use super::{Ablations, Model, ModelConfig, Plan, Snap, TreeRef};
use crate::model::synthetic::random_forest;
use crate::model::{fit_normalizer, Tree};

fn model(trees: &[Tree], ablations: Ablations) -> Model {
    let cfg = ModelConfig {
        feature: 16,
        hidden: 24,
        codebook: 16,
        ablations,
        normalizer: fit_normalizer(trees),
        ..ModelConfig::default()
    };
    Model::new(cfg, 3).unwrap()
}

fn max_diff(a: &Tensor, b: &Tensor) -> f32 {
    (a - b)
        .unwrap()
        .abs()
        .unwrap()
        .flatten_all()
        .unwrap()
        .max(0)
        .unwrap()
        .to_scalar::<f32>()
        .unwrap()
}

/// Inner codes with every row but the roots' shifted.
fn tamper_inner(plan: &Plan, inner: &Tensor) -> Tensor {
    let mut mask = vec![0.3f32; plan.num_up];
    for &r in &plan.roots_up {
        mask[r as usize] = 0.0;
    }
    let m = Tensor::from_vec(mask, (plan.num_up, 1), inner.device()).unwrap();
    inner.broadcast_add(&m).unwrap()
}

/// The plan with every symmetry parameter the top-down pass reads shifted.
fn tamper_sym(plan: &Plan) -> Plan {
    let mut p = plan.clone();
    for lv in &mut p.down {
        lv.sym_params.iter_mut().for_each(|v| *v += 0.5);
    }
    p
}

/// (change of outer codes under tampered non-root inner codes, under tampered symmetry inputs).
fn sensitivity(trees: &[Tree], a: Ablations) -> (f32, f32) {
    let m = model(trees, a);
    let refs: Vec<TreeRef> = trees.iter().map(Tree::as_ref).collect();
    let plan = m.plan(&refs).unwrap();
    let inner = encode(&m.nets, &plan, m.device(), &m.proto).unwrap();
    let dec = |p: &Plan, i: &Tensor| decode_outer(&m.nets, &m.config, &m.book, p, i, Snap::Off).unwrap();
    let base = dec(&plan, &inner);
    let by_inner = max_diff(&base, &dec(&plan, &tamper_inner(&plan, &inner)));
    let by_sym = max_diff(&base, &dec(&tamper_sym(&plan), &inner));
    (by_inner, by_sym)
}

fn forest() -> Vec<Tree> {
    let trees = random_forest(12, 9, &mut ChaCha8Rng::seed_from_u64(4));
    assert!(trees.iter().any(|t| t
        .hierarchy
        .nodes
        .iter()
        .any(|n| matches!(n, crate::structure::Node::Sym { .. }))));
    trees
}

#[test]
fn outer_codes_read_exactly_the_inputs_each_variant_allows() {
    let trees = forest();
    let full = sensitivity(&trees, Ablations::default());
    assert!(
        full.0 > 1e-3 && full.1 > 1e-3,
        "full SCORES reads siblings and symmetry: {full:?}"
    );
    let nosib = sensitivity(
        &trees,
        Ablations {
            no_sibling_inner: true,
            ..Ablations::default()
        },
    );
    assert!(
        nosib.0 < 1e-6,
        "no sibling inner code may reach an outer code: {nosib:?}"
    );
    assert!(
        nosib.1 > 1e-3,
        "the symmetry group still conditions the generator: {nosib:?}"
    );
    let concat = sensitivity(
        &trees,
        Ablations {
            no_sibling_inner: true,
            concat_parent_inner: true,
            ..Ablations::default()
        },
    );
    assert!(
        concat.0 > 1e-3,
        "the parent's inner code reaches its children: {concat:?}"
    );
    let global = sensitivity(&trees, Ablations::global_dae());
    assert!(
        global.0 < 1e-6 && global.1 < 1e-6,
        "the global baseline decodes from the root code alone: {global:?}"
    );
}

#[test]
fn decoder_input_sizes_follow_the_switches() {
    let trees = forest();
    let (f, s) = (16, super::SYM_SIZE);
    let rows = |m: &Model, name: &str| m.params().get(&format!("{name}.0.w")).unwrap().dims()[0];
    let full = model(&trees, Ablations::default());
    assert_eq!(rows(&full, "dec.adj_left"), 2 * f);
    assert_eq!(rows(&full, "dec.box"), 2 * f);
    assert_eq!(rows(&full, "dec.sym"), f + s);
    assert_eq!(rows(&full, "dec.sym_params"), 2 * f);
    let concat = model(
        &trees,
        Ablations {
            concat_parent_inner: true,
            ..Ablations::default()
        },
    );
    assert_eq!(rows(&concat, "dec.adj_right"), 3 * f);
    assert_eq!(rows(&concat, "dec.sym"), 2 * f + s);
    let noleaf = model(
        &trees,
        Ablations {
            no_leaf_inner: true,
            ..Ablations::default()
        },
    );
    assert_eq!(rows(&noleaf, "dec.box"), f);
    let global = model(&trees, Ablations::global_dae());
    assert_eq!(rows(&global, "dec.adj_left"), f);
    assert_eq!(rows(&global, "dec.box"), f);
    assert_eq!(rows(&global, "dec.sym"), f);
    assert_eq!(rows(&global, "dec.sym_params"), f);
}

#[test]
fn no_vq_never_snaps_and_global_needs_its_companions() {
    let trees = forest();
    let m = model(
        &trees,
        Ablations {
            no_vq: true,
            ..Ablations::default()
        },
    );
    let refs: Vec<TreeRef> = trees.iter().map(Tree::as_ref).collect();
    let plan = m.plan(&refs).unwrap();
    let hard = m.forward(&plan, Snap::Hard, true, false).unwrap();
    let off = m.forward(&plan, Snap::Off, true, false).unwrap();
    assert_eq!(
        max_diff(hard.boxes.as_ref().unwrap(), off.boxes.as_ref().unwrap()),
        0.0
    );
    // With a codebook prior, snapping changes the result.
    let vq = model(&trees, Ablations::default());
    let hard = vq.forward(&plan, Snap::Hard, true, false).unwrap();
    let off = vq.forward(&plan, Snap::Off, true, false).unwrap();
    assert!(max_diff(hard.boxes.as_ref().unwrap(), off.boxes.as_ref().unwrap()) > 1e-4);
    let cfg = ModelConfig {
        ablations: Ablations {
            global: true,
            ..Ablations::default()
        },
        ..ModelConfig::default()
    };
    let e = Model::new(cfg, 1)
        .err()
        .expect("inconsistent switches are refused");
    assert!(e.to_string().contains("global"), "{e}");
}
