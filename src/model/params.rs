//! Named trainable tensors. Initialisation draws from a seeded ChaCha stream (candle's own
//! random init cannot be seeded), so a given seed always builds the same network.

use candle_core::{DType, Device, Tensor, Var};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::collections::{BTreeMap, HashMap};
use std::path::Path;

use crate::error::{Error, Result};

/// Maps a candle error to our error type, naming what was being done.
pub(crate) fn ce(context: &str) -> impl Fn(candle_core::Error) -> Error + '_ {
    move |e| Error::invalid(context, e.to_string())
}

/// All tensors of a model by name, in name order.
#[derive(Clone)]
pub struct ParamStore {
    vars: BTreeMap<String, Var>,
    /// Device every tensor is created on.
    pub device: Device,
    /// Element type every tensor is stored in.
    pub dtype: DType,
    rng: ChaCha8Rng,
}

impl ParamStore {
    /// An empty store; `seed` starts the initialisation stream.
    pub fn new(seed: u64, device: Device, dtype: DType) -> Self {
        ParamStore {
            vars: BTreeMap::new(),
            device,
            dtype,
            rng: ChaCha8Rng::seed_from_u64(seed),
        }
    }

    /// A new tensor filled uniformly in `[-bound, bound]`.
    pub fn uniform(&mut self, name: &str, shape: &[usize], bound: f64) -> Result<Tensor> {
        let n: usize = shape.iter().product();
        let data: Vec<f64> = (0..n)
            .map(|_| self.rng.random_range(-1.0..=1.0) * bound)
            .collect();
        self.insert(name, data, shape)
    }

    /// A new tensor of zeros; errors when `name` is already defined.
    pub fn zeros(&mut self, name: &str, shape: &[usize]) -> Result<Tensor> {
        let n: usize = shape.iter().product();
        self.insert(name, vec![0.0; n], shape)
    }

    fn insert(&mut self, name: &str, data: Vec<f64>, shape: &[usize]) -> Result<Tensor> {
        if self.vars.contains_key(name) {
            return Err(Error::invalid("model", format!("parameter {name} defined twice")));
        }
        let t = Tensor::from_vec(data, shape, &self.device)
            .and_then(|t| t.to_dtype(self.dtype))
            .map_err(ce("model init"))?;
        let var = Var::from_tensor(&t).map_err(ce("model init"))?;
        let out = var.as_tensor().clone();
        self.vars.insert(name.to_string(), var);
        Ok(out)
    }

    /// Restarts the initialisation stream (for parameters added to a trained model).
    pub fn reseed(&mut self, seed: u64) {
        self.rng = ChaCha8Rng::seed_from_u64(seed);
    }

    /// The tensor named `name`, if there is one.
    pub fn get(&self, name: &str) -> Option<&Var> {
        self.vars.get(name)
    }

    /// Every parameter name, in name order.
    pub fn names(&self) -> impl Iterator<Item = &String> {
        self.vars.keys()
    }

    /// Vars whose name starts with any of `prefixes` (all when empty), in name order.
    pub fn vars_with(&self, prefixes: &[&str]) -> Vec<(String, Var)> {
        self.vars
            .iter()
            .filter(|(n, _)| prefixes.is_empty() || prefixes.iter().any(|p| n.starts_with(p)))
            .map(|(n, v)| (n.clone(), v.clone()))
            .collect()
    }

    /// Total number of elements over all tensors.
    pub fn num_params(&self) -> usize {
        self.vars.values().map(|v| v.elem_count()).sum()
    }

    /// Writes every tensor to a safetensors file.
    pub fn save(&self, path: &Path) -> Result<()> {
        let map: HashMap<String, Tensor> = self
            .vars
            .iter()
            .map(|(n, v)| (n.clone(), v.as_tensor().clone()))
            .collect();
        candle_core::safetensors::save(&map, path)
            .map_err(|e| Error::invalid(path.display().to_string(), e.to_string()))
    }

    /// Replaces every tensor by the one of the same name in a safetensors file. The file must
    /// hold exactly the same names and shapes; anything else is reported by name.
    pub fn load(&self, path: &Path) -> Result<()> {
        self.load_bytes(&crate::error::read_file(path)?, path)
    }

    /// [`ParamStore::load`] from the bytes of a safetensors file; `origin` names it in errors.
    pub fn load_bytes(&self, bytes: &[u8], origin: &Path) -> Result<()> {
        let path = origin;
        let loaded = candle_core::safetensors::load_buffer(bytes, &self.device)
            .map_err(|e| Error::parse(path, "safetensors", e.to_string()))?;
        let bad = |m: String| Err(Error::parse(path, "weights", m));
        for name in loaded.keys() {
            if !self.vars.contains_key(name) {
                return bad(format!(
                    "tensor {name} is not part of this model (the config and weights do not match)"
                ));
            }
        }
        for (name, var) in &self.vars {
            let Some(t) = loaded.get(name) else {
                return bad(format!(
                    "tensor {name} is missing (the config and weights do not match)"
                ));
            };
            if t.dims() != var.dims() {
                return bad(format!(
                    "tensor {name} has shape {:?} but the config says {:?}",
                    t.dims(),
                    var.dims()
                ));
            }
            let finite = t
                .to_dtype(DType::F64)
                .and_then(|t| t.flatten_all())
                .and_then(|t| t.to_vec1::<f64>())
                .map_err(ce("load weights"))?
                .iter()
                .all(|x| x.is_finite());
            if !finite {
                return bad(format!("tensor {name} holds NaN or infinite values"));
            }
            let t = t.to_dtype(self.dtype).map_err(ce("load weights"))?;
            var.set(&t).map_err(ce("load weights"))?;
        }
        Ok(())
    }
}
