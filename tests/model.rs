//! The SCORES networks and training on small synthetic forests.

use candle_core::{DType, Device, Tensor};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use scores::model::{Model, ModelConfig, Snap, TreeRef};
use scores::structure::Node;
use scores::train::data::{refs, Tree};
use scores::train::synthetic::{random_forest, random_tree};
use scores::train::{self, fit_normalizer, losses, noise, Stage, TrainConfig, TrainOptions};

fn forest(n: usize, seed: u64) -> Vec<Tree> {
    random_forest(n, 9, &mut ChaCha8Rng::seed_from_u64(seed))
}

fn small_config(trees: &[Tree]) -> ModelConfig {
    ModelConfig {
        feature: 16,
        hidden: 24,
        codebook: 16,
        normalizer: fit_normalizer(trees),
        ..ModelConfig::default()
    }
}

fn rows(t: &Tensor) -> Vec<Vec<f32>> {
    t.to_dtype(DType::F32).unwrap().to_vec2().unwrap()
}

#[test]
fn plan_covers_every_node_once_and_batching_matches_single_trees() {
    let trees = forest(6, 1);
    let model = Model::new(small_config(&trees), 3).unwrap();
    let plan = model.plan(&refs(&trees)).unwrap();
    let total: usize = trees.iter().map(|t| t.hierarchy.nodes.len()).sum();
    assert_eq!(plan.num_nodes(), total);
    assert_eq!(plan.num_up, total);
    let leaves: usize = trees.iter().map(|t| t.hierarchy.type_counts().0).sum();
    assert_eq!(plan.num_leaves(), leaves);
    // Rows are a permutation in both tables.
    let mut ups: Vec<u32> = plan.slots.iter().flatten().map(|s| s.unwrap().up).collect();
    let mut downs: Vec<u32> = plan.slots.iter().flatten().map(|s| s.unwrap().down).collect();
    ups.sort();
    downs.sort();
    assert_eq!(ups, (0..total as u32).collect::<Vec<_>>());
    assert_eq!(downs, (0..total as u32).collect::<Vec<_>>());

    // The forest at once gives the same codes and boxes as every tree alone.
    let all_in = model.encode(&refs(&trees)).unwrap();
    let all_out = model.decode_outer(&refs(&trees), true).unwrap();
    let all_adj = model.adjust(&refs(&trees), true).unwrap();
    for (t, tree) in trees.iter().enumerate() {
        let one = [tree.as_ref()];
        let a = model.encode(&one).unwrap();
        let b = model.decode_outer(&one, true).unwrap();
        let c = model.adjust(&one, true).unwrap();
        for id in 0..tree.hierarchy.nodes.len() {
            for (x, y) in all_in[t][id]
                .as_ref()
                .unwrap()
                .iter()
                .zip(a[0][id].as_ref().unwrap())
            {
                assert!((x - y).abs() < 1e-5, "inner code of tree {t} node {id}");
            }
            for (x, y) in all_out[t][id]
                .as_ref()
                .unwrap()
                .iter()
                .zip(b[0][id].as_ref().unwrap())
            {
                assert!((x - y).abs() < 1e-5, "outer code of tree {t} node {id}");
            }
        }
        for (x, y) in all_adj[t].boxes.iter().zip(&c[0].boxes) {
            assert!((x.center - y.center).norm() < 1e-4);
        }
    }
}

/// Replaces one number of a parameter tensor.
fn nudge(var: &candle_core::Var, i: usize, delta: f64) {
    let shape = var.dims().to_vec();
    let mut v: Vec<f64> = var.as_tensor().flatten_all().unwrap().to_vec1().unwrap();
    v[i] += delta;
    var.set(&Tensor::from_vec(v, shape, &Device::Cpu).unwrap())
        .unwrap();
}

fn check_grads(model: &Model, prefixes: &[&str], loss: &dyn Fn() -> Tensor) {
    let l = loss();
    let grads = l.backward().unwrap();
    let mut checked = 0;
    for (name, var) in model.params().vars_with(prefixes) {
        let g: Vec<f64> = match grads.get(var.as_tensor()) {
            Some(g) => g.flatten_all().unwrap().to_vec1().unwrap(),
            None => continue,
        };
        // A few entries of every tensor.
        for i in [0, g.len() / 2, g.len() - 1] {
            let eps = 1e-6;
            nudge(&var, i, eps);
            let up: f64 = loss().to_scalar().unwrap();
            nudge(&var, i, -2.0 * eps);
            let down: f64 = loss().to_scalar().unwrap();
            nudge(&var, i, eps);
            let fd = (up - down) / (2.0 * eps);
            let tol = 1e-6 + 1e-4 * fd.abs().max(g[i].abs());
            assert!(
                (fd - g[i]).abs() < tol,
                "{name}[{i}]: finite difference {fd} vs backprop {}",
                g[i]
            );
            checked += 1;
        }
    }
    assert!(checked >= 30, "only {checked} gradients checked");
}

#[test]
fn gradients_match_finite_differences() {
    let trees = forest(4, 2);
    let mut cfg = small_config(&trees);
    cfg.feature = 5;
    cfg.hidden = 6;
    cfg.codebook = 4;
    // Without snapping the loss is smooth (straight-through snapping is not differentiable
    // at a change of assignment).
    cfg.ablations.no_vq = true;
    let model = Model::new_on(cfg, 5, Device::Cpu, DType::F64).unwrap();
    let tc = TrainConfig::default();
    let r = refs(&trees);
    let commit = vec![true; r.len()];
    check_grads(&model, &["enc.", "dec."], &|| {
        losses::reconstruction(&model, &r, &r, &commit, false, &tc)
            .unwrap()
            .loss
    });
    // Synthesis decoder on the subtree of each tree's root child.
    let nodes: Vec<usize> = trees.iter().map(|t| t.hierarchy.root).collect();
    check_grads(&model, &["gen."], &|| {
        losses::synthesis(&model, &r, &nodes, &r, &tc).unwrap().loss
    });
}

fn weights(model: &Model) -> Vec<(String, Vec<f32>)> {
    model
        .params()
        .vars_with(&[])
        .into_iter()
        .map(|(n, v)| {
            let t = v.as_tensor().flatten_all().unwrap().to_dtype(DType::F32).unwrap();
            (n, t.to_vec1().unwrap())
        })
        .collect()
}

fn quick_train_config(epochs: [usize; 4]) -> TrainConfig {
    TrainConfig {
        seed: 11,
        epochs,
        batch: 16,
        lr: [3e-3, 1e-3, 3e-3, 3e-3],
        ..TrainConfig::default()
    }
}

#[test]
fn training_lowers_the_loss_and_the_model_reloads_identically() {
    let trees = forest(48, 3);
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("m");
    let opts = TrainOptions {
        out: out.clone(),
        model: small_config(&trees),
        train: quick_train_config([12, 2, 3, 2]),
        stages: Stage::ALL.to_vec(),
        resume: false,
        force: false,
        progress: false,
        stop_after: None,
    };
    let outcome = train::train(&opts, &trees).unwrap();
    assert!(outcome.complete);
    let vq: Vec<f64> = outcome
        .log
        .iter()
        .filter(|r| r.stage == Stage::Vqvae)
        .map(|r| r.boxes)
        .collect();
    assert_eq!(vq.len(), 12);
    assert!(
        vq[11] < 0.5 * vq[0],
        "box loss should fall: first {} last {}",
        vq[0],
        vq[11]
    );
    let synth: Vec<f64> = outcome
        .log
        .iter()
        .filter(|r| r.stage == Stage::Synth)
        .map(|r| r.loss)
        .collect();
    assert!(synth[2] < synth[0], "synthesis loss should fall: {synth:?}");
    assert!(out.join("log.csv").exists());
    assert!(out.join("loss_vqvae.png").exists());
    assert!(out.join("checkpoint/current/state.json").exists());

    // Save/load round trip: identical outputs.
    let loaded = Model::load(&out).unwrap();
    let test = forest(5, 99);
    let a = outcome.model.adjust(&refs(&test), true).unwrap();
    let b = loaded.adjust(&refs(&test), true).unwrap();
    for (x, y) in a.iter().zip(&b) {
        assert_eq!(x.boxes, y.boxes);
    }
    assert_eq!(
        outcome.model.vq_errors_forest(&refs(&test)).unwrap(),
        loaded.vq_errors_forest(&refs(&test)).unwrap()
    );
    assert_eq!(weights(&outcome.model), weights(&loaded));

    // Running again into the same folder refuses instead of overwriting.
    let err = train::train(&opts, &trees).err().unwrap().to_string();
    assert!(err.contains("--force"), "{err}");

    // Evaluation runs and reports sane numbers.
    let r = train::evaluate(&loaded, &test, &TrainConfig::default().noise, 2, 1).unwrap();
    assert!(r.box_error_snapped.is_finite() && r.box_error_snapped >= 0.0);
    assert!((0.0..=1.0).contains(&r.auc_root));
    assert!(r.codes_used >= 1 && r.codes_used <= 16);
    assert!(r.synth_cases > 0);
}

#[test]
fn a_resumed_run_equals_an_uninterrupted_one() {
    let trees = forest(24, 4);
    let dir = tempfile::tempdir().unwrap();
    let mk = |name: &str, stop: Option<usize>, resume: bool| TrainOptions {
        out: dir.path().join(name),
        model: small_config(&trees),
        train: quick_train_config([3, 2, 2, 1]),
        stages: Stage::ALL.to_vec(),
        resume,
        force: false,
        progress: false,
        stop_after: stop,
    };
    let full = train::train(&mk("full", None, false), &trees).unwrap();
    // Interrupted twice: inside stage 1, then inside stage 2.
    let a = train::train(&mk("cut", Some(2), false), &trees).unwrap();
    assert!(!a.complete);
    let b = train::train(&mk("cut", Some(2), true), &trees).unwrap();
    assert!(!b.complete);
    let c = train::train(&mk("cut", None, true), &trees).unwrap();
    assert!(c.complete);
    assert_eq!(weights(&full.model), weights(&c.model));
    let strip = |l: &[train::LogRow]| {
        l.iter()
            .map(|r| (r.stage, r.epoch, r.step, r.loss, r.vq, r.codes_used))
            .collect::<Vec<_>>()
    };
    assert_eq!(strip(&full.log), strip(&c.log));
    // Resuming with other settings is refused.
    let mut other = mk("cut", None, true);
    other.train.seed = 12;
    assert!(train::train(&other, &trees).is_err());

    // A kill between the two renames of a checkpoint, with the model file already a step
    // ahead: the resume still repeats no epoch.
    let k = train::train(&mk("kill", Some(3), false), &trees).unwrap();
    assert!(!k.complete);
    let kill = dir.path().join("kill");
    let err = Model::load(&kill).err().expect("an unfinished model is refused");
    assert!(err.to_string().contains("not finished"), "{err}");
    std::fs::rename(kill.join("checkpoint/current"), kill.join("checkpoint/previous")).unwrap();
    let ahead = train::train(&mk("ahead", Some(4), false), &trees).unwrap();
    ahead.model.save_unfinished(&kill).unwrap();
    let k = train::train(&mk("kill", None, true), &trees).unwrap();
    assert_eq!(weights(&full.model), weights(&k.model));
    assert_eq!(strip(&full.log), strip(&k.log));

    // A finished model is not replaced or trained further without force; with force a later
    // stage keeps the log of the earlier ones.
    let again = mk("full", None, false);
    let err = train::train(&again, &trees).err().expect("refused without force");
    assert!(err.to_string().contains("--force"), "{err}");
    let mut further = mk("full", None, false);
    further.stages = vec![Stage::Synth];
    further.force = true;
    let f = train::train(&further, &trees).unwrap();
    assert_eq!(
        f.log.len(),
        full.log.len() + 2,
        "the earlier epochs' log was lost"
    );
    // Weights changed behind the config's back are refused.
    let w = dir.path().join("full/model.safetensors");
    let mut bytes = std::fs::read(&w).unwrap();
    let n = bytes.len();
    bytes[n - 1] ^= 1;
    std::fs::write(&w, bytes).unwrap();
    let err = Model::load(dir.path().join("full"))
        .err()
        .expect("tampered weights refused");
    assert!(err.to_string().contains("weights_sha256"), "{err}");
}

#[test]
fn mismatched_config_and_weights_are_named() {
    let trees = forest(4, 5);
    let dir = tempfile::tempdir().unwrap();
    let model = Model::new(small_config(&trees), 1).unwrap();
    model.save(dir.path()).unwrap();
    let path = dir.path().join("config.json");
    let text = std::fs::read_to_string(&path).unwrap();
    std::fs::write(&path, text.replace("\"feature\": 16", "\"feature\": 17")).unwrap();
    let err = Model::load(dir.path()).err().unwrap().to_string();
    assert!(
        err.contains("model.safetensors") && err.contains("shape"),
        "{err}"
    );
    std::fs::write(&path, text.replace("\"feature\": 16", "\"feature\": \"x\"")).unwrap();
    let err = Model::load(dir.path()).err().unwrap().to_string();
    assert!(err.contains("config.json") && err.contains("feature"), "{err}");
    std::fs::write(&path, &text).unwrap();
    std::fs::write(dir.path().join("model.safetensors"), b"garbage").unwrap();
    assert!(Model::load(dir.path()).is_err());
}

#[test]
fn synthesis_respects_its_guards_and_gives_valid_trees() {
    let trees = forest(4, 6);
    let mut cfg = small_config(&trees);
    cfg.max_depth = 4;
    cfg.max_nodes = 9;
    let model = Model::new(cfg, 2).unwrap();
    let r = refs(&trees);
    let nodes: Vec<usize> = trees.iter().map(|t| t.hierarchy.root).collect();
    let mut codes = model.synthesis_codes(&r, &nodes).unwrap();
    // Random codes too, to reach every branch of the decoder.
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    for _ in 0..20 {
        codes.push(
            (0..32)
                .map(|_| rand::Rng::random_range(&mut rng, -1.0..1.0))
                .collect(),
        );
    }
    for s in model.synthesize(&codes).unwrap() {
        s.hierarchy.validate(s.boxes.len()).unwrap();
        assert!(s.hierarchy.nodes.len() <= 9);
        assert!(s.hierarchy.depth() <= 4);
    }
    assert!(model.synthesize(&[vec![0.0; 5]]).is_err());
    assert!(model.synthesize(&[vec![f32::NAN; 32]]).is_err());
}

#[test]
fn vq_errors_are_per_node_and_zero_at_leaves() {
    let trees = forest(3, 7);
    let model = Model::new(small_config(&trees), 4).unwrap();
    let t = &trees[0];
    // Many candidate hierarchies over the same boxes.
    let hs = vec![t.hierarchy.clone(), t.hierarchy.clone()];
    let e = model.vq_errors(&t.boxes, &hs).unwrap();
    assert_eq!(e.len(), 2);
    assert_eq!(e[0], e[1]);
    for (id, n) in t.hierarchy.nodes.iter().enumerate() {
        match n {
            Node::Leaf { .. } => assert_eq!(e[0][id], 0.0),
            _ => assert!(e[0][id] > 0.0),
        }
    }
    // A hierarchy that does not fit the boxes is an error, not a panic.
    let bad = vec![scores::structure::Hierarchy::leaf(99)];
    assert!(model.vq_errors(&t.boxes, &bad).is_err());
    let nan = vec![scores::geom::Obb::axis_aligned(
        scores::geom::Vec3::new(f64::NAN, 0.0, 0.0),
        scores::geom::Vec3::new(1.0, 1.0, 1.0),
    )];
    let one = scores::structure::Hierarchy::leaf(0);
    assert!(model
        .vq_errors_forest(&[TreeRef {
            boxes: &nan,
            hierarchy: &one
        }])
        .is_err());
    // Straight-through snapping equals hard snapping in the forward pass.
    let plan = model.plan(&refs(&trees)).unwrap();
    let a = model.forward(&plan, Snap::Hard, true, false).unwrap();
    let b = model.forward(&plan, Snap::StraightThrough, true, false).unwrap();
    let (ra, rb) = (rows(a.boxes.as_ref().unwrap()), rows(b.boxes.as_ref().unwrap()));
    for (x, y) in ra.iter().flatten().zip(rb.iter().flatten()) {
        assert!((x - y).abs() < 1e-5);
    }
}

#[test]
fn corruptions_change_part_counts_and_keep_trees_valid() {
    let mut rng = ChaCha8Rng::seed_from_u64(8);
    for k in 0..40 {
        let t = random_tree(3 + k % 8, &mut rng);
        let n = t.hierarchy.root;
        let leaves = t.leaf_counts()[n];
        if let Some((r, top)) = noise::remove_part(&t, n, &mut rng) {
            r.hierarchy.validate(r.boxes.len()).unwrap();
            assert!(r.leaf_counts()[top] < leaves);
        }
        let (d, top) = noise::duplicate_part(&t, n, &mut rng).unwrap();
        d.hierarchy.validate(d.boxes.len()).unwrap();
        assert_eq!(d.leaf_counts()[top], leaves + 1);
        let z = noise::noisy(&t, &noise::NoiseConfig::default(), 1.0, 2.0, &mut rng);
        assert_eq!(z.hierarchy.nodes.len(), t.hierarchy.nodes.len());
        assert_ne!(z.boxes, t.boxes);
        for b in &z.boxes {
            assert!((b.axes[0].norm() - 1.0).abs() < 1e-9 && b.axes[0].dot(&b.axes[1]).abs() < 1e-9);
        }
    }
}

#[test]
fn roc_auc_counts_pairs() {
    use scores::train::eval::roc_auc;
    assert_eq!(roc_auc(&[1.0, 2.0], &[3.0, 4.0]), 1.0);
    assert_eq!(roc_auc(&[3.0, 4.0], &[1.0, 2.0]), 0.0);
    assert_eq!(roc_auc(&[1.0, 1.0], &[1.0, 1.0]), 0.5);
    assert!((roc_auc(&[1.0, 3.0], &[2.0, 4.0]) - 0.75).abs() < 1e-12);
}

/// Real GRASS chairs through the batched networks: plan sizes, a training step and VQ errors
/// of many candidate hierarchies (needs the shared data).
#[test]
fn grass_chairs_run_through_the_networks() {
    use scores::io::grass::{self, GrassData};
    let Some(dir) = scores::shared_data_for_test(&format!("grass-chairs/{}", grass::OP_FILE))
        .map(|f| f.parent().unwrap().to_path_buf())
    else {
        return;
    };
    let data = GrassData::read(&dir).unwrap();
    let shapes: Vec<_> = (0..48).map(|i| data.decode(i).unwrap().shape).collect();
    let (trees, skipped) = scores::train::data::trees_of(&shapes).unwrap();
    assert!(skipped.is_empty());
    let model = Model::new(small_config(&trees), 1).unwrap();
    let plan = model.plan(&refs(&trees)).unwrap();
    let nodes: usize = trees.iter().map(|t| t.hierarchy.nodes.len()).sum();
    assert_eq!(plan.num_nodes(), nodes);
    assert!(!plan.sym_keys.is_empty(), "GRASS chairs have symmetry nodes");
    let tc = TrainConfig::default();
    let r = refs(&trees);
    let bl = losses::reconstruction(&model, &r, &r, &vec![true; r.len()], false, &tc).unwrap();
    assert!(bl.terms.total.is_finite() && bl.terms.total > 0.0);
    let t = &trees[0];
    let e = model
        .vq_errors(&t.boxes, &vec![t.hierarchy.clone(); 100])
        .unwrap();
    assert_eq!(e.len(), 100);
    let adj = model.adjust(&r, true).unwrap();
    assert!(adj
        .iter()
        .all(|a| a.boxes.iter().all(|b| b.center.iter().all(|v| v.is_finite()))));
}

#[test]
fn every_ablation_trains_a_step_and_round_trips() {
    use scores::model::Ablations;
    let trees = forest(8, 9);
    let r = refs(&trees);
    let tc = TrainConfig::default();
    let variants = [
        Ablations {
            no_sibling_inner: true,
            ..Ablations::default()
        },
        Ablations {
            concat_parent_inner: true,
            ..Ablations::default()
        },
        Ablations {
            no_leaf_inner: true,
            ..Ablations::default()
        },
        Ablations {
            no_vq: true,
            ..Ablations::default()
        },
    ];
    for a in variants {
        let mut cfg = small_config(&trees);
        cfg.ablations = a;
        let model = Model::new(cfg, 1).unwrap();
        let commit = vec![true; r.len()];
        let bl = losses::reconstruction(&model, &r, &r, &commit, true, &tc).unwrap();
        let mut adam =
            scores::train::adam::Adam::new(model.params().vars_with(&["enc.", "dec."]), 1e-3).unwrap();
        adam.step(&bl.loss.backward().unwrap()).unwrap();
        let dir = tempfile::tempdir().unwrap();
        model.save(dir.path()).unwrap();
        let back = Model::load(dir.path()).unwrap();
        assert_eq!(back.config.ablations, a);
        let x = model.adjust(&r, true).unwrap();
        let y = back.adjust(&r, true).unwrap();
        assert_eq!(x[0].boxes, y[0].boxes);
    }
}
