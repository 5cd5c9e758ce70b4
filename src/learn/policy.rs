//! Gaussian policy with a state-independent log-std, as skrl's `GaussianMixin` (algo.md §1.4),
//! and the deterministic mean-action policy that checkpoints save and `ductbench fly` loads.
//!
//! `log_std` is a trainable vector of length A, hard-clamped to `[min, max]` (gradient zero
//! outside, passed through on the bounds as `torch.clamp`). Actions are `a = μ + σ·ε`, with no
//! tanh squash and no clipping (the env clips). The log-density of a row is
//! `Σ_a −(a−μ)²/(2σ²) − log σ − ½ ln 2π`, computed in f64 from f32 inputs.

use crate::base::codec::{Reader, Writer};
use crate::base::error::{Error, Result};
use crate::learn::scaler::RunningStandardScaler;
use crate::nn::shape::{MlpShape, ShapeWorkspace};
use std::path::Path;

/// `½ ln 2π`.
pub const HALF_LN_2PI: f64 = 0.918_938_533_204_672_8;

/// The clamped log-std in f64.
pub fn clamp_log_std(log_std: &[f32], bounds: [f64; 2]) -> Vec<f64> {
    log_std
        .iter()
        .map(|&l| (l as f64).clamp(bounds[0], bounds[1]))
        .collect()
}

/// Samples `out = μ + σ·ε` (rows of A), with `σ = exp(clamped log_std)` rounded to f32.
pub fn sample(mean: &[f32], log_std: &[f64], noise: &[f32], out: &mut [f32]) {
    let a = log_std.len();
    let sd: Vec<f32> = log_std.iter().map(|&l| libm::exp(l) as f32).collect();
    for ((m, e), o) in mean
        .chunks_exact(a)
        .zip(noise.chunks_exact(a))
        .zip(out.chunks_exact_mut(a))
    {
        for j in 0..a {
            o[j] = m[j] + sd[j] * e[j];
        }
    }
}

/// Log-density of each row of `actions` under `N(mean, exp(log_std))`, summed over A.
pub fn log_prob(mean: &[f32], log_std: &[f64], actions: &[f32], out: &mut [f64]) {
    let a = log_std.len();
    let inv_var: Vec<f64> = log_std.iter().map(|&l| libm::exp(-2.0 * l)).collect();
    for ((m, x), o) in mean
        .chunks_exact(a)
        .zip(actions.chunks_exact(a))
        .zip(out.iter_mut())
    {
        let mut s = 0.0;
        for j in 0..a {
            let d = x[j] as f64 - m[j] as f64;
            s += -0.5 * d * d * inv_var[j] - log_std[j] - HALF_LN_2PI;
        }
        *o = s;
    }
}

/// Entropy of one action dimension with log-std `l`: `½ + ½ ln 2π + l`.
pub fn entropy_1d(l: f64) -> f64 {
    0.5 + HALF_LN_2PI + l
}

/// Gradients of `Σ_r g_r · logp_r`: into `d_mean` (rows × A, overwritten) and `d_log_std`
/// (length A, accumulated, before the clamp mask).
pub fn log_prob_backward(
    mean: &[f32],
    log_std: &[f64],
    actions: &[f32],
    g: &[f64],
    d_mean: &mut [f32],
    d_log_std: &mut [f64],
) {
    let a = log_std.len();
    let inv_var: Vec<f64> = log_std.iter().map(|&l| libm::exp(-2.0 * l)).collect();
    for (((m, x), &gr), dm) in mean
        .chunks_exact(a)
        .zip(actions.chunks_exact(a))
        .zip(g)
        .zip(d_mean.chunks_exact_mut(a))
    {
        for j in 0..a {
            let d = x[j] as f64 - m[j] as f64;
            dm[j] = (gr * d * inv_var[j]) as f32;
            d_log_std[j] += gr * (d * d * inv_var[j] - 1.0);
        }
    }
}

/// Magic of a saved [`MeanPolicy`] (`ckpt-<k>.policy`).
pub const POLICY_MAGIC: &[u8; 8] = b"DBPOLCY1";

/// The deterministic policy: `act(obs) = actor(S(obs))`, the Gaussian's mean (no noise).
///
/// File format (`ckpt-<k>.policy`, little-endian): magic `DBPOLCY1`; `u64` count + `u64` layer
/// sizes `[obs, hidden…, act]`; `u8` scaler flag, then (if set) `u64 n + f64[n]` mean,
/// `u64 n + f64[n]` var, `f64` count; `u64 n + f32[n]` actor parameters (layout of
/// [`crate::nn::Mlp`]); `u64 n + f64[n]` clamped log-std (informational); only when
/// [`MeanPolicy::tanh`] is set, one `u8` 1 (so files without the flag keep the original bytes
/// and older files load with `tanh = false`); FNV-1a 64 of all preceding bytes.
#[derive(Clone, Debug, PartialEq)]
pub struct MeanPolicy {
    /// The actor network.
    pub actor: MlpShape,
    /// Actor parameters.
    pub params: Vec<f32>,
    /// Observation scaler (None = identity).
    pub scaler: Option<RunningStandardScaler>,
    /// The clamped log-std at save time (not used by `act`).
    pub log_std: Vec<f64>,
    /// Apply `tanh` to the network output (a SAC actor trained with `tanh_squash` or
    /// `mean_tanh`: the mean action is `tanh(net(s))`); false for PPO and the paper's SAC.
    pub tanh: bool,
}

impl MeanPolicy {
    /// Observation length.
    pub fn obs_dim(&self) -> usize {
        self.actor.input()
    }
    /// Action length.
    pub fn act_dim(&self) -> usize {
        self.actor.output()
    }
    /// Mean actions for a batch: `obs` is `rows × obs_dim`, `out` is `rows × act_dim`.
    /// Deterministic and independent of how the caller batches rows.
    pub fn act(&self, obs: &[f32], out: &mut [f32]) {
        let mut ws = ShapeWorkspace::default();
        self.act_with(obs, out, &mut ws);
    }
    /// [`act`](Self::act) reusing a workspace.
    pub fn act_with(&self, obs: &[f32], out: &mut [f32], ws: &mut ShapeWorkspace) {
        let rows = obs.len() / self.obs_dim();
        assert_eq!(obs.len(), rows * self.obs_dim());
        assert_eq!(out.len(), rows * self.act_dim());
        let y = match &self.scaler {
            Some(s) => {
                let mut x = vec![0.0; obs.len()];
                s.normalize(obs, &mut x);
                self.actor.forward(&self.params, &x, ws)
            }
            None => self.actor.forward(&self.params, obs, ws),
        };
        out.copy_from_slice(y);
        if self.tanh {
            for o in out.iter_mut() {
                *o = libm::tanh(*o as f64) as f32;
            }
        }
    }

    /// The file bytes (see the type's docs).
    pub fn to_bytes(&self) -> Vec<u8> {
        let mut w = Writer::default();
        w.magic(POLICY_MAGIC);
        self.put(&mut w);
        if self.tanh {
            w.u8(1);
        }
        w.finish()
    }
    pub(crate) fn put(&self, w: &mut Writer) {
        w.u64s(
            &self
                .actor
                .sizes()
                .iter()
                .map(|&s| s as u64)
                .collect::<Vec<_>>(),
        );
        put_scaler(w, &self.scaler);
        w.f32s(&self.params);
        w.f64s(&self.log_std);
    }
    pub(crate) fn get(r: &mut Reader) -> Result<Self> {
        let sizes: Vec<usize> = r.u64s()?.into_iter().map(|s| s as usize).collect();
        if sizes.len() < 2 || sizes.iter().any(|&s| s == 0 || s > 1 << 20) {
            return Err(r.err("bad layer sizes"));
        }
        let actor = MlpShape::new(&sizes);
        let scaler = get_scaler(r, sizes[0])?;
        let params = r.f32s()?;
        if params.len() != actor.num_params() {
            return Err(r.err("parameter count does not match the layer sizes"));
        }
        let log_std = r.f64s()?;
        if log_std.len() != actor.output() {
            return Err(r.err("log-std length does not match the action size"));
        }
        Ok(MeanPolicy {
            actor,
            params,
            scaler,
            log_std,
            tanh: false,
        })
    }
    /// Saves atomically and durably (`fsync`) to `path`.
    pub fn save(&self, path: &Path) -> Result<()> {
        crate::base::io::write_durable(path, &self.to_bytes())
    }
    /// Loads a file written by [`save`](Self::save) (checksum and sizes verified).
    pub fn load(path: &Path) -> Result<Self> {
        let bytes = std::fs::read(path).map_err(|source| Error::Read {
            path: path.to_path_buf(),
            source,
        })?;
        let mut r = Reader::new(&bytes, path, POLICY_MAGIC)?;
        let mut p = Self::get(&mut r)?;
        if r.end().is_err() {
            // The optional trailer: the tanh flag.
            if r.u8()? != 1 {
                return Err(r.err("bad tanh flag"));
            }
            p.tanh = true;
            r.end()?;
        }
        Ok(p)
    }
}

pub(crate) fn put_scaler(w: &mut Writer, s: &Option<RunningStandardScaler>) {
    match s {
        None => w.u8(0),
        Some(s) => {
            w.u8(1);
            w.f64s(&s.mean);
            w.f64s(&s.var);
            w.f64(s.count);
        }
    }
}

pub(crate) fn get_scaler(r: &mut Reader, size: usize) -> Result<Option<RunningStandardScaler>> {
    match r.u8()? {
        0 => Ok(None),
        1 => {
            let mean = r.f64s()?;
            let var = r.f64s()?;
            let count = r.f64()?;
            if mean.len() != size || var.len() != size {
                return Err(r.err("scaler size mismatch"));
            }
            Ok(Some(RunningStandardScaler { mean, var, count }))
        }
        _ => Err(r.err("bad scaler flag")),
    }
}
