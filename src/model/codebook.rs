//! The VQ codebook over outer codes of internal nodes. Entries move by exponential moving
//! averages of the codes assigned to them (VQ-VAE's EMA variant); entries nobody uses are
//! restarted on random codes of the current batch. The averages live in the model's
//! parameter store, so a checkpoint resumes them exactly.

use candle_core::{DType, Tensor, Var};
use rand::Rng;

use super::params::{ce, ParamStore};
use crate::error::Result;

/// The VQ codebook: `size` entries of length `dim`, fitted by moving averages, not by
/// gradients.
#[derive(Clone)]
pub struct Codebook {
    /// The entries, `[size, dim]` (parameter `vq.entries`), written by
    /// [`Codebook::init_from`] and [`Codebook::ema_update`].
    pub entries: Var,
    ema_count: Var,
    ema_sum: Var,
    /// Number of entries K (the config's `codebook`).
    pub size: usize,
    /// Length of every entry: the model's code length (the config's `feature`).
    pub dim: usize,
}

/// Codebook statistics over a set of codes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Usage {
    /// Entries that at least one code snaps to.
    pub used: usize,
    /// exp(entropy) of the assignment histogram: the effective number of entries.
    pub perplexity: f64,
}

impl Codebook {
    /// Registers the entries (small random values) and zeroed moving averages in `ps` under
    /// `vq.` names; errors when those names are taken.
    pub fn new(ps: &mut ParamStore, size: usize, dim: usize) -> Result<Self> {
        // Small random entries; real values come from the first batch (`init_from`).
        ps.uniform("vq.entries", &[size, dim], 0.1)?;
        ps.zeros("vq.ema_count", &[size])?;
        ps.zeros("vq.ema_sum", &[size, dim])?;
        let get = |n: &str| ps.get(n).expect("just made").clone();
        Ok(Codebook {
            entries: get("vq.entries"),
            ema_count: get("vq.ema_count"),
            ema_sum: get("vq.ema_sum"),
            size,
            dim,
        })
    }

    /// Nearest entry of every row of `z` ([n, dim]) by one matmul: argmin ||e||^2 - 2 z.e.
    /// Returns the indices and the (detached) snapped codes.
    pub fn nearest(&self, z: &Tensor) -> Result<(Tensor, Tensor)> {
        super::timing::vq_search(|| self.nearest_untimed(z))
    }

    fn nearest_untimed(&self, z: &Tensor) -> Result<(Tensor, Tensor)> {
        let e = self.entries.as_detached_tensor();
        let f = ce("codebook search");
        let e2 = e.sqr().and_then(|s| s.sum(1)).map_err(&f)?;
        let dots = z.detach().matmul(&e.t().map_err(&f)?).map_err(&f)?;
        let dist = (dots * -2.0)
            .and_then(|d| d.broadcast_add(&e2.unsqueeze(0)?))
            .map_err(&f)?;
        let idx = dist.argmin(1).map_err(&f)?;
        let q = e.index_select(&idx, 0).map_err(&f)?;
        Ok((idx, q))
    }

    /// Squared distance of each row of `z` to its snapped code: E_VQ.
    pub fn errors(z: &Tensor, q: &Tensor) -> Result<Tensor> {
        (z - q)
            .and_then(|d| d.sqr())
            .and_then(|d| d.sum(1))
            .map_err(ce("vq error"))
    }

    /// Whether the moving averages have seen data yet.
    pub fn initialised(&self) -> Result<bool> {
        let c: Vec<f32> = self
            .ema_count
            .as_tensor()
            .to_dtype(DType::F32)
            .and_then(|t| t.to_vec1())
            .map_err(ce("codebook"))?;
        Ok(c.iter().any(|&v| v > 0.0))
    }

    /// Sets every entry to a random code of `z` (distinct rows when there are enough).
    pub fn init_from(&self, z: &Tensor, rng: &mut impl Rng) -> Result<()> {
        let rows = to_rows(z)?;
        if rows.is_empty() {
            return Ok(());
        }
        let mut order: Vec<usize> = (0..rows.len()).collect();
        for i in (1..order.len()).rev() {
            order.swap(i, rng.random_range(0..=i));
        }
        let mut e = Vec::with_capacity(self.size * self.dim);
        for k in 0..self.size {
            let r = &rows[order[k % order.len()]];
            // Entries drawn from the same row are jittered apart.
            let jitter = if k >= order.len() { 1e-3 } else { 0.0 };
            e.extend(r.iter().map(|v| v + jitter * rng.random_range(-1.0f32..1.0)));
        }
        self.write(&e, &vec![1.0; self.size], &e)
    }

    /// One EMA step from the codes `z` ([n, dim]) assigned to `idx`; entries whose average
    /// count falls below `dead` are restarted on random rows of `z`.
    pub fn ema_update(
        &self,
        z: &Tensor,
        idx: &Tensor,
        decay: f32,
        dead: f32,
        rng: &mut impl Rng,
    ) -> Result<()> {
        let rows = to_rows(z)?;
        if rows.is_empty() {
            return Ok(());
        }
        let idx: Vec<u32> = idx.to_vec1().map_err(ce("codebook update"))?;
        let (k, d) = (self.size, self.dim);
        let mut count: Vec<f32> = vec1(self.ema_count.as_tensor())?;
        let mut sum: Vec<f32> = vec1(&self.ema_sum.as_tensor().flatten_all().map_err(ce("ema"))?)?;
        let mut bc = vec![0.0f32; k];
        let mut bs = vec![0.0f32; k * d];
        for (r, &i) in rows.iter().zip(&idx) {
            let i = i as usize;
            bc[i] += 1.0;
            for (a, v) in bs[i * d..(i + 1) * d].iter_mut().zip(r) {
                *a += v;
            }
        }
        for i in 0..k {
            count[i] = decay * count[i] + (1.0 - decay) * bc[i];
        }
        for (s, b) in sum.iter_mut().zip(&bs) {
            *s = decay * *s + (1.0 - decay) * b;
        }
        let mut e = vec![0.0f32; k * d];
        for i in 0..k {
            if count[i] < dead {
                // Restart: a random code of this batch, counted as lightly used.
                let r = &rows[rng.random_range(0..rows.len())];
                count[i] = dead.max(1e-3) * 2.0;
                for j in 0..d {
                    sum[i * d + j] = r[j] * count[i];
                }
            }
            for j in 0..d {
                e[i * d + j] = sum[i * d + j] / count[i];
            }
        }
        self.write(&e, &count, &sum)
    }

    fn write(&self, entries: &[f32], count: &[f32], sum: &[f32]) -> Result<()> {
        let f = ce("codebook update");
        let dev = self.entries.device();
        let dt = self.entries.dtype();
        let mk = |v: &[f32], shape: &[usize]| Tensor::from_slice(v, shape, dev).and_then(|t| t.to_dtype(dt));
        self.entries
            .set(&mk(entries, &[self.size, self.dim]).map_err(&f)?)
            .map_err(&f)?;
        self.ema_count
            .set(&mk(count, &[self.size]).map_err(&f)?)
            .map_err(&f)?;
        self.ema_sum
            .set(&mk(sum, &[self.size, self.dim]).map_err(&f)?)
            .map_err(&f)?;
        Ok(())
    }

    /// Entries used and perplexity of the assignments `idx`.
    pub fn usage(&self, idx: &[u32]) -> Usage {
        let mut hist = vec![0usize; self.size];
        for &i in idx {
            hist[i as usize] += 1;
        }
        let n = idx.len().max(1) as f64;
        let entropy: f64 = hist
            .iter()
            .filter(|&&c| c > 0)
            .map(|&c| {
                let p = c as f64 / n;
                -p * p.ln()
            })
            .sum();
        Usage {
            used: hist.iter().filter(|&&c| c > 0).count(),
            perplexity: entropy.exp(),
        }
    }
}

fn vec1(t: &Tensor) -> Result<Vec<f32>> {
    t.to_dtype(DType::F32)
        .and_then(|t| t.to_vec1())
        .map_err(ce("codebook"))
}

fn to_rows(z: &Tensor) -> Result<Vec<Vec<f32>>> {
    z.detach()
        .to_dtype(DType::F32)
        .and_then(|t| t.to_vec2())
        .map_err(ce("codebook"))
}
