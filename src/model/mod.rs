//! The SCORES networks (candle): box encoder/decoder, inner-code encoders, outer-code
//! decoders, node classifier, VQ codebook and the synthesis decoder, evaluated over whole
//! forests at once by a level-by-level batched evaluator ([`fold`]).
//!
//! Trees stay plain Rust ([`crate::structure`]); [`plan::Plan`] turns a forest into index
//! lists and [`Model`] turns results back into boxes, symmetries and hierarchies.

#[cfg(test)]
mod ablation_tests;
pub mod codebook;
pub mod config;
mod fast;
#[cfg(test)]
pub(crate) use fast::checks::same_as_tensors;
pub mod fold;
pub mod nets;
pub mod nn;
pub mod params;
pub mod plan;
pub mod residual;
pub mod shipped;
pub mod symparams;
mod synth;
pub mod synthetic;
pub mod timing;
pub mod tree;

pub use codebook::{Codebook, Usage};
pub use config::{Ablations, ModelConfig, Normalizer, BOX_SIZE, SYM_SIZE};
pub use fold::{Forward, Snap};
use plan::check_forest;
pub use plan::{Plan, TreeRef};
pub use synth::Synthesized;
pub use tree::{canonical_box, canonical_boxes, fit_normalizer, Tree};

use candle_core::{DType, Device, Tensor};
use serde::{Deserialize, Serialize};
use std::path::Path;

use crate::error::{read_text, Error, Result};
use crate::geom::{Obb, Symmetry, Vec3};
use crate::structure::{Hierarchy, Node, NodeId};
use nets::Nets;
use params::{ce, ParamStore};

/// File names inside a model folder.
pub const CONFIG_FILE: &str = "config.json";
/// Name of the weights file (safetensors) inside a model folder.
pub const WEIGHTS_FILE: &str = "model.safetensors";
const FORMAT: &str = "scores-model";
const VERSION: u32 = 1;

/// `config.json` of a model folder.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct ConfigFile {
    format: String,
    version: u32,
    config: ModelConfig,
    /// Absent in folders of older releases (loaded without the check).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    integrity: Option<Integrity>,
}

/// The completion and integrity record of a model folder, in `config.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Integrity {
    /// SHA-256 of `model.safetensors` as written with this config.
    pub weights_sha256: String,
    /// Whether training finished every stage it was asked for (a folder written during
    /// training says `false` until then).
    pub finished: bool,
}

/// Hex SHA-256 of a byte string.
pub fn sha256_hex(bytes: &[u8]) -> String {
    use sha2::Digest;
    sha2::Sha256::digest(bytes)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

/// The trained SCORES model.
#[derive(Clone)]
pub struct Model {
    /// Sizes, switches and normalisation the networks were built with (saved as
    /// `config.json`).
    pub config: ModelConfig,
    pub(crate) ps: ParamStore,
    pub(crate) nets: Nets,
    pub(crate) book: Codebook,
    /// A zero-size tensor of the model's dtype and device, used to type input rows.
    pub(crate) proto: Tensor,
}

/// Result of local adjustment of one tree.
#[derive(Debug, Clone)]
pub struct Adjusted {
    /// New boxes, indexed like the input boxes. Parts that are not leaves of the hierarchy
    /// (symmetry copies) keep their input box.
    pub boxes: Vec<Obb>,
    /// Decoded symmetry of every symmetry node: its id, the raw GRASS numbers and a group of
    /// the input's kind and count built from them.
    pub symmetries: Vec<(NodeId, [f32; SYM_SIZE], Symmetry)>,
}

impl Model {
    /// A freshly initialised model on the CPU in f32.
    pub fn new(config: ModelConfig, seed: u64) -> Result<Self> {
        Self::new_on(config, seed, Device::Cpu, DType::F32)
    }

    /// A freshly initialised model on `device` with weights of type `dtype`; `seed` fixes the
    /// initial weights. Errors when `config` is invalid ([`ModelConfig::validate`]).
    pub fn new_on(config: ModelConfig, seed: u64, device: Device, dtype: DType) -> Result<Self> {
        config.validate()?;
        let mut ps = ParamStore::new(seed, device.clone(), dtype);
        let nets = Nets::new(&mut ps, &config)?;
        let book = Codebook::new(&mut ps, config.codebook, config.feature)?;
        let proto = Tensor::zeros(0, dtype, &device).map_err(ce("model"))?;
        Ok(Model {
            config,
            ps,
            nets,
            book,
            proto,
        })
    }

    /// Adds a freshly initialised corrector ([`nets::Corrector`]) to a trained model (its
    /// other weights stay as they are); a model that has one is returned unchanged.
    pub fn with_corrector(mut self, seed: u64) -> Result<Self> {
        if self.nets.fix.is_some() {
            return Ok(self);
        }
        self.config.corrector = true;
        self.ps.reseed(seed);
        self.nets.fix = Some(nets::Corrector::new(&mut self.ps, &self.config)?);
        Ok(self)
    }

    /// The device the weights live on.
    pub fn device(&self) -> &Device {
        &self.ps.device
    }

    /// Total number of numbers in the parameter store (weights and the codebook's moving
    /// averages).
    pub fn num_params(&self) -> usize {
        self.ps.num_params()
    }

    /// The named tensors of every network and of the codebook.
    pub fn params(&self) -> &ParamStore {
        &self.ps
    }

    /// The VQ codebook over the outer codes of internal nodes.
    pub fn codebook(&self) -> &Codebook {
        &self.book
    }

    /// Writes `config.json` and `model.safetensors` into `dir` (created if needed) as a
    /// finished model.
    pub fn save(&self, dir: impl AsRef<Path>) -> Result<()> {
        self.save_marked(dir.as_ref(), true)
    }

    /// Writes the model as one still in training: [`Model::load`] refuses it.
    pub fn save_unfinished(&self, dir: impl AsRef<Path>) -> Result<()> {
        self.save_marked(dir.as_ref(), false)
    }

    /// Weights first, then the config that records their hash, each written to a temporary
    /// file and renamed: a kill in between leaves a mismatch [`Model::load`] reports.
    fn save_marked(&self, dir: &Path, finished: bool) -> Result<()> {
        std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
        let weights = dir.join(WEIGHTS_FILE);
        let tmp = dir.join(format!(".{WEIGHTS_FILE}.partial-{}", std::process::id()));
        self.ps.save(&tmp)?;
        let bytes = crate::error::read_file(&tmp)?;
        std::fs::rename(&tmp, &weights).map_err(|e| Error::io(&weights, e))?;
        let cf = ConfigFile {
            format: FORMAT.into(),
            version: VERSION,
            config: self.config.clone(),
            integrity: Some(Integrity {
                weights_sha256: sha256_hex(&bytes),
                finished,
            }),
        };
        let text = serde_json::to_string_pretty(&cf).expect("config serialises");
        crate::io::staged::write_file_atomic(&dir.join(CONFIG_FILE), text.as_bytes())
    }

    /// Reads a finished model folder written by [`Model::save`] (CPU, f32), checking the
    /// weights against the config's hash and that every weight is finite.
    pub fn load(dir: impl AsRef<Path>) -> Result<Self> {
        Self::load_on(dir, Device::Cpu)
    }

    /// [`Model::load`] with the weights placed on `device` (in f32).
    pub fn load_on(dir: impl AsRef<Path>, device: Device) -> Result<Self> {
        Self::load_checked(dir.as_ref(), device, false)
    }

    /// Reads a model folder also when its training has not finished (to resume it).
    pub fn load_unfinished(dir: impl AsRef<Path>) -> Result<Self> {
        Self::load_checked(dir.as_ref(), Device::Cpu, true)
    }

    /// The integrity record of a model folder (`None` for folders of older releases).
    pub fn integrity(dir: impl AsRef<Path>) -> Result<Option<Integrity>> {
        Ok(Self::read_config(&dir.as_ref().join(CONFIG_FILE))?.integrity)
    }

    fn load_checked(dir: &Path, device: Device, unfinished_ok: bool) -> Result<Self> {
        crate::io::staged::check_not_staging(dir)?;
        let config = read_text(dir.join(CONFIG_FILE))?;
        let weights = crate::error::read_file(dir.join(WEIGHTS_FILE))?;
        Self::from_contents(dir, &config, &weights, device, unfinished_ok)
    }

    /// A model from the contents of its two files (`dir` names them in errors): what
    /// [`Model::load`] and the shipped models ([`shipped`]) share.
    fn from_contents(
        dir: &Path,
        config: &str,
        weights_bytes: &[u8],
        device: Device,
        unfinished_ok: bool,
    ) -> Result<Self> {
        let path = dir.join(CONFIG_FILE);
        let cf = Self::parse_config(config, &path)?;
        cf.config.validate().map_err(|e| e.in_file(&path))?;
        let weights = dir.join(WEIGHTS_FILE);
        if let Some(rec) = &cf.integrity {
            if !rec.finished && !unfinished_ok {
                return Err(Error::invalid(
                    dir.display().to_string(),
                    "holds a model whose training has not finished; resume it with \
                     `scores train --resume` (same options) or use a finished model",
                ));
            }
            if sha256_hex(weights_bytes) != rec.weights_sha256 {
                return Err(Error::parse(
                    &weights,
                    "integrity",
                    format!(
                        "does not match the weights_sha256 recorded in {CONFIG_FILE} (changed since, \
                         or written by an interrupted run); train the model again"
                    ),
                ));
            }
        }
        let model = Self::new_on(cf.config, 0, device, DType::F32)?;
        model.ps.load_bytes(weights_bytes, &weights)?;
        Ok(model)
    }

    /// A shipped model by name ([`shipped::SHIPPED`]), from the copy inside the library.
    pub fn load_shipped(name: &str) -> Result<Self> {
        let s = shipped::find(name).ok_or_else(|| shipped::unknown(name))?;
        Self::from_contents(Path::new(s.name), s.config, s.weights, Device::Cpu, false)
    }

    /// A model given as a folder or as the name of a shipped model: an existing folder is
    /// loaded ([`Model::load`]); otherwise a shipped model's name (`chair`), or a path whose
    /// last component is one (`models/chair`, so the checkout's paths work from any folder),
    /// gives the copy inside the library.
    pub fn open(spec: impl AsRef<Path>) -> Result<Self> {
        let spec = spec.as_ref();
        if spec.is_dir() {
            return Self::load(spec);
        }
        let name = spec.file_name().and_then(|n| n.to_str()).unwrap_or_default();
        match shipped::find(name) {
            Some(_) if spec.components().count() == 1 || !spec.exists() => {
                if spec.components().count() > 1 {
                    tracing::info!(
                        "{} is not a folder: using the shipped model {name}",
                        spec.display()
                    );
                }
                Self::load_shipped(name)
            }
            _ => Self::load(spec).map_err(|e| match e {
                Error::Io { .. } => Error::invalid(
                    spec.display().to_string(),
                    format!(
                        "is neither a model folder ({e}) nor {}",
                        shipped::names_for_message()
                    ),
                ),
                other => other,
            }),
        }
    }

    fn read_config(path: &Path) -> Result<ConfigFile> {
        Self::parse_config(&read_text(path)?, path)
    }

    fn parse_config(text: &str, path: &Path) -> Result<ConfigFile> {
        let cf: ConfigFile = serde_path_to_error::deserialize(&mut serde_json::Deserializer::from_str(text))
            .map_err(|e| Error::parse(path, e.path().to_string(), e.into_inner().to_string()))?;
        if cf.format != FORMAT || cf.version != VERSION {
            return Err(Error::parse(
                path,
                "format",
                format!("{} v{} is not a {FORMAT} v{VERSION} file", cf.format, cf.version),
            ));
        }
        Ok(cf)
    }

    /// Lays out a forest for this model.
    pub fn plan(&self, forest: &[TreeRef]) -> Result<Plan> {
        Plan::new(forest, &self.config.normalizer)
    }

    /// The batched pass over a plan (see [`fold::forward`]).
    pub fn forward(&self, plan: &Plan, mode: Snap, heads: bool, vq: bool) -> Result<Forward> {
        let mode = if self.config.ablations.no_vq {
            Snap::Off
        } else {
            mode
        };
        fold::forward(self, plan, mode, heads, vq)
    }

    /// Inner codes of every node of every tree (`None` for unreachable nodes).
    pub fn encode(&self, forest: &[TreeRef]) -> Result<Vec<Vec<Option<Vec<f32>>>>> {
        let plan = self.plan(forest)?;
        let inner = fold::encode(&self.nets, &plan, self.device(), &self.proto)?;
        per_node(&plan, &inner, |s| s.up)
    }

    /// Outer codes of every node, parents snapped to the codebook when `snap`.
    pub fn decode_outer(&self, forest: &[TreeRef], snap: bool) -> Result<Vec<Vec<Option<Vec<f32>>>>> {
        let plan = self.plan(forest)?;
        let f = self.forward(&plan, if snap { Snap::Hard } else { Snap::Off }, false, false)?;
        per_node(&plan, &f.outer, |s| s.down)
    }

    /// E_VQ of every node of every tree of a forest: ||z_q(x_out) - x_out||^2 at internal
    /// nodes (outer codes decoded with snapped parents, as during adjustment), 0 at leaves.
    pub fn vq_errors_forest(&self, forest: &[TreeRef]) -> Result<Vec<Vec<f64>>> {
        if fast::applies(self) {
            check_forest(forest)?;
            if let Some(e) = fast::vq_errors(self, forest) {
                return Ok(e);
            }
        }
        self.vq_errors_forest_tensors(forest)
    }

    /// [`Model::vq_errors_forest`] through the batched tensor pass ([`fold::forward`]).
    pub(crate) fn vq_errors_forest_tensors(&self, forest: &[TreeRef]) -> Result<Vec<Vec<f64>>> {
        let plan = self.plan(forest)?;
        let f = self.forward(&plan, Snap::Hard, false, true)?;
        let mut out: Vec<Vec<f64>> = forest
            .iter()
            .map(|t| vec![0.0; t.hierarchy.nodes.len()])
            .collect();
        if let (Some(z), Some((_, q))) = (&f.internal, &f.snapped) {
            let e: Vec<f32> = to_f32(&Codebook::errors(z, q)?)?.to_vec1().map_err(ce("vq"))?;
            for (&(t, id), v) in plan.internal_keys.iter().zip(e) {
                out[t][id] = v as f64;
            }
        }
        Ok(out)
    }

    /// [`Model::vq_errors_forest`] for many candidate hierarchies over the same boxes (the
    /// form hierarchy inference asks for).
    pub fn vq_errors(&self, boxes: &[Obb], hierarchies: &[Hierarchy]) -> Result<Vec<Vec<f64>>> {
        let forest: Vec<TreeRef> = hierarchies
            .iter()
            .map(|h| TreeRef { boxes, hierarchy: h })
            .collect();
        self.vq_errors_forest(&forest)
    }

    /// E_VQ of each tree's root taken as a standalone substructure: its outer code is the
    /// root code decoded from its own inner code.
    pub fn root_vq_errors(&self, forest: &[TreeRef]) -> Result<Vec<f64>> {
        let plan = self.plan(forest)?;
        let inner = fold::encode(&self.nets, &plan, self.device(), &self.proto)?;
        let roots = inner
            .index_select(&fold::idx(&plan.roots_up, self.device())?, 0)
            .map_err(ce("roots"))?;
        let z = self.nets.dec.root.forward(&roots)?;
        let (_, q) = self.book.nearest(&z)?;
        let e: Vec<f32> = to_f32(&Codebook::errors(&z, &q)?)?.to_vec1().map_err(ce("vq"))?;
        Ok(e.into_iter().map(|v| v as f64).collect())
    }

    /// Local adjustment: encode, decode with internal outer codes snapped to the codebook
    /// (when `snap`), and read back new boxes and symmetry parameters.
    pub fn adjust(&self, forest: &[TreeRef], snap: bool) -> Result<Vec<Adjusted>> {
        if fast::applies(self) {
            check_forest(forest)?;
            if let Some(h) = fast::heads(self, forest, snap) {
                return Ok(self.adjusted_from(forest, &h.leaves, &h.syms));
            }
        }
        self.adjust_tensors(forest, snap)
    }

    /// Boxes and symmetries from decoded numbers (normalised; leaf and symmetry node ids per tree).
    fn adjusted_from(
        &self,
        forest: &[TreeRef],
        leaves: &[Vec<(NodeId, [f32; BOX_SIZE])>],
        syms: &[Vec<(NodeId, [f32; SYM_SIZE])>],
    ) -> Vec<Adjusted> {
        let norm = &self.config.normalizer;
        let mut out: Vec<Adjusted> = forest
            .iter()
            .map(|t| Adjusted {
                boxes: t.boxes.to_vec(),
                symmetries: Vec::new(),
            })
            .collect();
        for (t, tree) in forest.iter().enumerate() {
            for (id, b) in &leaves[t] {
                let Node::Leaf { part } = tree.hierarchy.nodes[*id] else {
                    unreachable!()
                };
                out[t].boxes[part] = box_from_params(&norm.denorm_box(b));
            }
        }
        for (t, tree) in forest.iter().enumerate() {
            let h = tree.hierarchy;
            for (id, p) in &syms[t] {
                let p = norm.denorm_sym(p);
                let Node::Sym { child, symmetry, .. } = &h.nodes[*id] else {
                    unreachable!()
                };
                let c = symparams::generator_center(h, &out[t].boxes, *child);
                out[t]
                    .symmetries
                    .push((*id, p, symparams::decode_like(&p, symmetry, &c)));
            }
        }
        out
    }

    /// [`Model::adjust`] through the batched tensor pass.
    pub(crate) fn adjust_tensors(&self, forest: &[TreeRef], snap: bool) -> Result<Vec<Adjusted>> {
        let plan = self.plan(forest)?;
        let mode = if snap { Snap::Hard } else { Snap::Off };
        let f = self.forward(&plan, mode, true, false)?;
        let boxes = to_f32(f.fixed_boxes.as_ref().or(f.boxes.as_ref()).expect("heads"))?
            .to_vec2::<f32>()
            .map_err(ce("boxes"))?;
        let norm = &self.config.normalizer;
        let mut out: Vec<Adjusted> = forest
            .iter()
            .map(|t| Adjusted {
                boxes: t.boxes.to_vec(),
                symmetries: Vec::new(),
            })
            .collect();
        for (&(t, id), b) in plan.leaf_keys.iter().zip(&boxes) {
            let Node::Leaf { part } = forest[t].hierarchy.nodes[id] else {
                unreachable!()
            };
            out[t].boxes[part] = box_from_params(&norm.denorm_box(b));
        }
        if let Some(s) = f.fixed_syms.as_ref().or(f.syms.as_ref()) {
            let syms = to_f32(s)?.to_vec2::<f32>().map_err(ce("symmetries"))?;
            for (&(t, id), p) in plan.sym_keys.iter().zip(&syms) {
                let p = norm.denorm_sym(p);
                let h = forest[t].hierarchy;
                let Node::Sym { child, symmetry, .. } = &h.nodes[id] else {
                    unreachable!()
                };
                let c = symparams::generator_center(h, &out[t].boxes, *child);
                out[t]
                    .symmetries
                    .push((id, p, symparams::decode_like(&p, symmetry, &c)));
            }
        }
        Ok(out)
    }

    /// The synthesis code [x_in, x_out] of one node per tree (`nodes[t]` in tree t), with
    /// the outer code snapped to the codebook (what full re-synthesis starts from).
    pub fn synthesis_codes(&self, forest: &[TreeRef], nodes: &[NodeId]) -> Result<Vec<Vec<f32>>> {
        if fast::applies(self) && nodes.len() == forest.len() {
            check_forest(forest)?;
            match fast::synthesis_codes(self, forest, nodes) {
                Some(Ok(codes)) => return Ok(codes),
                Some(Err(t)) => {
                    return Err(Error::invalid(
                        format!("tree {t}"),
                        format!("node {} is not in the tree", nodes[t]),
                    ))
                }
                None => {}
            }
        }
        self.synthesis_codes_tensors(forest, nodes)
    }

    /// [`Model::synthesis_codes`] through the batched tensor pass.
    pub(crate) fn synthesis_codes_tensors(
        &self,
        forest: &[TreeRef],
        nodes: &[NodeId],
    ) -> Result<Vec<Vec<f32>>> {
        let plan = self.plan(forest)?;
        let t = self.synthesis_code_tensor(&plan, nodes)?;
        to_f32(&t)?.to_vec2().map_err(ce("codes"))
    }

    pub(crate) fn synthesis_code_tensor(&self, plan: &Plan, nodes: &[NodeId]) -> Result<Tensor> {
        if nodes.len() != plan.num_trees {
            return Err(Error::invalid(
                "synthesis codes",
                format!("{} nodes for {} trees", nodes.len(), plan.num_trees),
            ));
        }
        let f = self.forward(plan, Snap::Hard, false, false)?;
        let mut up = Vec::with_capacity(nodes.len());
        let mut down = Vec::with_capacity(nodes.len());
        for (t, &n) in nodes.iter().enumerate() {
            let s =
                plan.slots[t].get(n).copied().flatten().ok_or_else(|| {
                    Error::invalid(format!("tree {t}"), format!("node {n} is not in the tree"))
                })?;
            up.push(s.up);
            down.push(s.down);
        }
        let dev = self.device();
        let xi = f
            .inner
            .index_select(&fold::idx(&up, dev)?, 0)
            .map_err(ce("codes"))?;
        let mut xo = f
            .outer
            .index_select(&fold::idx(&down, dev)?, 0)
            .map_err(ce("codes"))?;
        if !self.config.ablations.no_vq {
            xo = self.book.nearest(&xo)?.1;
        }
        nn::cat_cols(&[&xi, &xo])
    }

    /// Re-synthesises substructures from codes of length 2F (see [`Model::synthesis_codes`]):
    /// new node types, boxes and symmetries, within the configured depth and size guards.
    pub fn synthesize(&self, codes: &[Vec<f32>]) -> Result<Vec<Synthesized>> {
        synth::synthesize(self, codes)
    }
}

fn to_f32(t: &Tensor) -> Result<Tensor> {
    t.to_dtype(DType::F32).map_err(ce("read back"))
}

fn per_node(
    plan: &Plan,
    table: &Tensor,
    row: impl Fn(&plan::Slot) -> u32,
) -> Result<Vec<Vec<Option<Vec<f32>>>>> {
    let rows: Vec<Vec<f32>> = to_f32(table)?.to_vec2().map_err(ce("codes"))?;
    Ok(plan
        .slots
        .iter()
        .map(|tree| {
            tree.iter()
                .map(|s| s.as_ref().map(|s| rows[row(s) as usize].clone()))
                .collect()
        })
        .collect())
}

/// A valid box from 12 decoded numbers: axes orthonormalised (Gram-Schmidt, falling back to
/// the world axes when degenerate), lengths made positive.
pub fn box_from_params(p: &[f32; BOX_SIZE]) -> Obb {
    let v = |i: usize| Vec3::new(p[i] as f64, p[i + 1] as f64, p[i + 2] as f64);
    let center = v(0);
    let center = if center.iter().all(|x| x.is_finite()) {
        center
    } else {
        Vec3::zeros()
    };
    let lengths = v(3).map(|l| if l.is_finite() { l.abs().max(1e-4) } else { 1e-4 });
    let mut a1 = v(6);
    if !(a1.iter().all(|x| x.is_finite()) && a1.norm() > 1e-6) {
        a1 = Vec3::x();
    }
    let a1 = a1.normalize();
    let mut a2 = v(9);
    if !a2.iter().all(|x| x.is_finite()) {
        a2 = Vec3::y();
    }
    let mut a2o = a2 - a1 * a1.dot(&a2);
    if a2o.norm() < 1e-6 {
        // Any direction orthogonal to a1.
        let t = if a1.x.abs() < 0.9 { Vec3::x() } else { Vec3::y() };
        a2o = t - a1 * a1.dot(&t);
    }
    Obb::from_frame(center, lengths, a1, a2o.normalize())
}
