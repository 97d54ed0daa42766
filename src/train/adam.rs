//! Adam with its whole state (moments and step count) saveable, so a resumed run continues
//! exactly where it stopped (candle-nn's optimisers keep their state private).

use candle_core::backprop::GradStore;
use candle_core::{Tensor, Var};
use std::collections::HashMap;
use std::path::Path;

use crate::error::{Error, Result};
use crate::model::params::ce;

/// Adam with bias correction and global-norm gradient clipping over named parameters; its
/// moments can be saved and loaded ([`Adam::save`], [`Adam::load`]).
pub struct Adam {
    params: Vec<(String, Var)>,
    m: Vec<Tensor>,
    v: Vec<Tensor>,
    /// Updates done so far (the `t` of the bias correction).
    pub step: u64,
    /// Learning rate, the same for every step.
    pub lr: f64,
    /// Decay of the running mean of the gradients (0.9).
    pub beta1: f64,
    /// Decay of the running mean of the squared gradients (0.999).
    pub beta2: f64,
    /// Added to the root of the squared-gradient mean, against division by zero (1e-8).
    pub eps: f64,
    /// Gradients are scaled down to this global norm when larger (0 = no clipping).
    pub clip: f64,
}

impl Adam {
    /// An optimiser of `params` (name, variable) at learning rate `lr`: zero moments, the usual
    /// betas, clipping at norm 5.
    pub fn new(params: Vec<(String, Var)>, lr: f64) -> Result<Self> {
        let zeros = |v: &Var| v.zeros_like().map_err(ce("adam"));
        let m = params.iter().map(|(_, v)| zeros(v)).collect::<Result<Vec<_>>>()?;
        let v = params.iter().map(|(_, v)| zeros(v)).collect::<Result<Vec<_>>>()?;
        Ok(Adam {
            params,
            m,
            v,
            step: 0,
            lr,
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
            clip: 5.0,
        })
    }

    /// One update from the gradients of a loss. Returns the gradient norm before clipping.
    pub fn step(&mut self, grads: &GradStore) -> Result<f64> {
        let f = ce("adam step");
        let mut sq = 0.0f64;
        let gs: Vec<Option<Tensor>> = self
            .params
            .iter()
            .map(|(_, p)| grads.get(p.as_tensor()).map(|g| g.detach()))
            .collect();
        for g in gs.iter().flatten() {
            sq += g
                .sqr()
                .and_then(|s| s.sum_all())
                .and_then(|s| s.to_dtype(candle_core::DType::F64))
                .and_then(|s| s.to_scalar::<f64>())
                .map_err(&f)?;
        }
        let norm = sq.sqrt();
        let scale = if self.clip > 0.0 && norm > self.clip {
            self.clip / norm
        } else {
            1.0
        };
        self.step += 1;
        let t = self.step as i32;
        let bc1 = 1.0 - self.beta1.powi(t);
        let bc2 = 1.0 - self.beta2.powi(t);
        for (i, g) in gs.into_iter().enumerate() {
            let Some(g) = g else { continue };
            let g = (g * scale).map_err(&f)?;
            let m = ((&self.m[i] * self.beta1).map_err(&f)? + (&g * (1.0 - self.beta1)).map_err(&f)?)
                .map_err(&f)?;
            let v = ((&self.v[i] * self.beta2).map_err(&f)?
                + (g.sqr().map_err(&f)? * (1.0 - self.beta2)).map_err(&f)?)
            .map_err(&f)?;
            let denom = (&v / bc2)
                .and_then(|x| x.sqrt())
                .and_then(|x| x + self.eps)
                .map_err(&f)?;
            let upd = (m.clone() / bc1)
                .and_then(|x| x / denom)
                .and_then(|x| x * self.lr)
                .map_err(&f)?;
            let p = &self.params[i].1;
            p.set(&(p.as_tensor() - upd).map_err(&f)?).map_err(&f)?;
            // Detached, or every step's moments would keep the previous step's graph alive.
            self.m[i] = m.detach();
            self.v[i] = v.detach();
        }
        Ok(norm)
    }

    /// Writes the moments (`m.<name>`, `v.<name>`) to a safetensors file.
    pub fn save(&self, path: &Path) -> Result<()> {
        let mut map = HashMap::new();
        for (i, (n, _)) in self.params.iter().enumerate() {
            map.insert(format!("m.{n}"), self.m[i].clone());
            map.insert(format!("v.{n}"), self.v[i].clone());
        }
        candle_core::safetensors::save(&map, path)
            .map_err(|e| Error::invalid(path.display().to_string(), e.to_string()))
    }

    /// Reads moments written by [`Adam::save`] for the same parameters.
    pub fn load(&mut self, path: &Path, step: u64) -> Result<()> {
        let dev = self.params.first().map(|(_, v)| v.device().clone());
        let Some(dev) = dev else { return Ok(()) };
        let map = candle_core::safetensors::load(path, &dev)
            .map_err(|e| Error::parse(path, "safetensors", e.to_string()))?;
        for (i, (n, p)) in self.params.iter().enumerate() {
            for (key, slot) in [
                (format!("m.{n}"), &mut self.m[i]),
                (format!("v.{n}"), &mut self.v[i]),
            ] {
                let t = map.get(&key).ok_or_else(|| {
                    Error::parse(path, &key, "missing (the optimiser state is for another model)")
                })?;
                if t.dims() != p.dims() {
                    return Err(Error::parse(path, &key, "has the wrong shape"));
                }
                *slot = t.clone();
            }
        }
        self.step = step;
        Ok(())
    }
}
