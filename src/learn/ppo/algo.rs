//! PPO's pieces as pure functions (algo.md §1.7): GAE, advantage normalisation, the
//! KL-adaptive learning rate, the KL estimate and the minibatch loss with its gradient.
//! Reductions are f64 sums in index order (skrl uses f32 tensors; the difference is rounding).

#![allow(clippy::needless_range_loop)] // index loops mirror the formulas

use crate::learn::policy::{clamp_log_std, entropy_1d, log_prob, log_prob_backward};
use crate::learn::ppo::PpoConfig;
use crate::nn::shape::{MlpShape, ShapeWorkspace};

/// Generalised advantage estimation over a time-major rollout (`t·N + env`), skrl 1.4.3 U-2:
/// `adv = r[i] − v[i] + γ·(1 − done[i])·(v_next + λ·adv)`, `done = terminated | truncated`,
/// `v_next = values[i+1]` (the next row of the same env) or `last_values` on the last step.
/// Returns `(advantages, returns = advantages + values)`, unnormalised, f64.
pub fn gae(
    rewards: &[f64],
    values: &[f32],
    dones: &[bool],
    last_values: &[f32],
    gamma: f64,
    lambda: f64,
) -> (Vec<f64>, Vec<f64>) {
    let n = last_values.len();
    let len = rewards.len();
    assert!(n > 0 && len.is_multiple_of(n) && values.len() == len && dones.len() == len);
    let t_len = len / n;
    let mut adv = vec![0.0f64; len];
    for e in 0..n {
        let mut a = 0.0f64;
        for i in (0..t_len).rev() {
            let k = i * n + e;
            let nv = if i + 1 < t_len {
                values[k + n] as f64
            } else {
                last_values[e] as f64
            };
            let not_done = if dones[k] { 0.0 } else { 1.0 };
            a = rewards[k] - values[k] as f64 + gamma * not_done * (nv + lambda * a);
            adv[k] = a;
        }
    }
    let ret = adv
        .iter()
        .zip(values)
        .map(|(&a, &v)| a + v as f64)
        .collect();
    (adv, ret)
}

/// `(x − mean(x)) / (std(x) + 1e-8)` over all entries, unbiased std, as skrl (once per update).
pub fn normalize_advantages(adv: &[f64]) -> Vec<f32> {
    let n = adv.len() as f64;
    let mean = adv.iter().sum::<f64>() / n;
    let var = if adv.len() > 1 {
        adv.iter().map(|&a| (a - mean) * (a - mean)).sum::<f64>() / (n - 1.0)
    } else {
        0.0
    };
    let sd = libm::sqrt(var);
    adv.iter()
        .map(|&a| ((a - mean) / (sd + 1e-8)) as f32)
        .collect()
}

/// skrl's `KLAdaptiveLR` (rl_games): `lr / lr_factor` (≥ min_lr) when `kl > thr·kl_factor`,
/// `lr · lr_factor` (≤ max_lr) when `kl < thr / kl_factor`, unchanged otherwise (strict
/// comparisons). Stepped once per epoch with the mean minibatch KL.
#[derive(Clone, Debug, PartialEq)]
pub struct KlAdaptiveLr {
    /// KL threshold (paper 0.01).
    pub kl_threshold: f64,
    /// Lower bound (1e-6).
    pub min_lr: f64,
    /// Upper bound (1e-2).
    pub max_lr: f64,
    /// KL band factor (2).
    pub kl_factor: f64,
    /// Learning-rate factor (1.5).
    pub lr_factor: f64,
}

impl KlAdaptiveLr {
    /// The scheduler of `cfg`.
    pub fn from_config(cfg: &PpoConfig) -> Self {
        KlAdaptiveLr {
            kl_threshold: cfg.kl_threshold,
            min_lr: cfg.lr_bounds[0],
            max_lr: cfg.lr_bounds[1],
            kl_factor: cfg.kl_factor,
            lr_factor: cfg.lr_factor,
        }
    }
    /// The learning rate after one step with `kl`.
    pub fn step(&self, lr: f64, kl: f64) -> f64 {
        if kl > self.kl_threshold * self.kl_factor {
            (lr / self.lr_factor).max(self.min_lr)
        } else if kl < self.kl_threshold / self.kl_factor {
            (lr * self.lr_factor).min(self.max_lr)
        } else {
            lr
        }
    }
}

/// The KL estimate skrl logs and schedules on: `mean(e^d − 1 − d)`, `d = logp_new − logp_old`.
pub fn approx_kl(logp_new: &[f64], logp_old: &[f64]) -> f64 {
    let s: f64 = logp_new
        .iter()
        .zip(logp_old)
        .map(|(&n, &o)| {
            let d = n - o;
            libm::exp(d) - 1.0 - d
        })
        .sum();
    s / logp_new.len() as f64
}

/// Where each block lives in the flat parameter vector `[actor | log_std | critic]`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ParamLayout {
    /// Actor parameter count.
    pub actor: usize,
    /// Action dimension (log-std length).
    pub act: usize,
    /// Critic parameter count.
    pub critic: usize,
}

impl ParamLayout {
    /// Total length.
    pub fn len(&self) -> usize {
        self.actor + self.act + self.critic
    }
    /// Always false.
    pub fn is_empty(&self) -> bool {
        false
    }
    /// Splits a flat vector into (actor, log_std, critic).
    pub fn split<'a>(&self, p: &'a [f32]) -> (&'a [f32], &'a [f32], &'a [f32]) {
        let (a, rest) = p.split_at(self.actor);
        let (l, c) = rest.split_at(self.act);
        (a, l, c)
    }
    /// Mutable [`split`](Self::split).
    pub fn split_mut<'a>(&self, p: &'a mut [f32]) -> (&'a mut [f32], &'a mut [f32], &'a mut [f32]) {
        let (a, rest) = p.split_at_mut(self.actor);
        let (l, c) = rest.split_at_mut(self.act);
        (a, l, c)
    }
}

/// One minibatch, everything already in the learner's spaces: `obs` normalised by the state
/// scaler, `returns`/`values_old` normalised by the value scaler, `advantages` normalised.
pub struct Minibatch<'a> {
    /// Normalised observations, `B × obs_dim`.
    pub obs: &'a [f32],
    /// Taken actions, `B × A`.
    pub actions: &'a [f32],
    /// Log-probabilities at collection, `B`.
    pub logp_old: &'a [f64],
    /// Normalised advantages, `B`.
    pub advantages: &'a [f32],
    /// Returns in value-scaler space, `B`.
    pub returns: &'a [f32],
    /// Values at collection in value-scaler space, `B`.
    pub values_old: &'a [f32],
}

/// The loss terms of one minibatch (f64).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct LossParts {
    /// Clipped surrogate `−mean(min(Âρ, Â·clip(ρ)))`.
    pub policy: f64,
    /// `value_loss_scale · mean((R − v)²)` (v optionally clipped).
    pub value: f64,
    /// `−entropy_loss_scale · mean(H)` over B × A.
    pub entropy: f64,
    /// `mean(e^d − 1 − d)` before the step.
    pub kl: f64,
}

impl LossParts {
    /// `policy + entropy + value`, the quantity differentiated.
    pub fn total(&self) -> f64 {
        self.policy + self.entropy + self.value
    }
}

/// Rows per forward/backward pass inside [`loss_and_grad`]: the activations of one chunk
/// (≈ 3.2 MB per network) are kept instead of a whole minibatch's (≈ 0.9 GB at the paper's
/// 524,288 rows), which also saves the page faults of touching that memory. 2048 rows keep
/// both networks' chunk in the L3 beside the packed weights; 8192 rows (≈ 13 MB each) fill
/// most of a 32 MiB L3 that other tenants share. Update wall time at 8192 rows over 2048
/// (medians of 5): 1.07× on 1 thread and 1.01× on 2 at the paper's size on a 2-vCPU AVX-512
/// EPYC (2 MiB L2 per core); on a 2-vCPU AVX2 EPYC (1 MiB L2 per core), 1 thread, 512 envs,
/// 1.23× over 1024 rows, which timed as 2048 did. A multiple
/// of [`crate::nn::kernels::KC`], so the weight-gradient reduction blocks fall where one
/// whole-batch pass puts them, and every running sum is carried across chunks in row order:
/// the bytes are those of one pass over the minibatch.
pub const LOSS_CHUNK_ROWS: usize = 2048;

/// Scratch buffers of [`loss_and_grad`].
#[derive(Default)]
pub struct LossWorkspace {
    /// Actor workspace.
    pub actor: ShapeWorkspace,
    /// Critic workspace.
    pub critic: ShapeWorkspace,
    logp: Vec<f64>,
    g: Vec<f64>,
    out: Vec<f32>,
    d_mean: Vec<f32>,
    d_v: Vec<f32>,
    chunk_rows: usize,
}

impl LossWorkspace {
    /// A workspace running the loss in chunks of `chunk_rows` rows (a positive multiple of
    /// [`crate::nn::kernels::KC`]; the default is [`LOSS_CHUNK_ROWS`]). The bytes do not
    /// depend on it.
    ///
    /// # Panics
    /// If `chunk_rows` is not a positive multiple of 256.
    pub fn with_chunk_rows(chunk_rows: usize) -> Self {
        assert!(
            chunk_rows > 0 && chunk_rows.is_multiple_of(crate::nn::kernels::KC),
            "chunk_rows must be a positive multiple of {}",
            crate::nn::kernels::KC
        );
        LossWorkspace {
            chunk_rows,
            ..Default::default()
        }
    }
}

/// The PPO loss of `mb` (skrl 1.4.3 U-5) and its gradient w.r.t. the flat parameters
/// `[actor | log_std | critic]`, written into `grad` (overwritten). Runs over the minibatch in
/// chunks of [`LOSS_CHUNK_ROWS`] (same bytes as one pass).
#[allow(clippy::too_many_arguments)]
pub fn loss_and_grad(
    cfg: &PpoConfig,
    actor: &MlpShape,
    critic: &MlpShape,
    layout: &ParamLayout,
    params: &[f32],
    mb: &Minibatch,
    grad: &mut [f32],
    ws: &mut LossWorkspace,
) -> LossParts {
    let (pa, pl, pc) = layout.split(params);
    let a_dim = layout.act;
    let b = mb.logp_old.len();
    let bf = b as f64;
    let od = mb.obs.len().checked_div(b).unwrap_or(0);
    let ls = clamp_log_std(pl, cfg.log_std_bounds);
    let (ga, gl, gc) = layout.split_mut(grad);
    ga.fill(0.0);
    gl.fill(0.0);
    gc.fill(0.0);
    let ch = if ws.chunk_rows == 0 {
        LOSS_CHUNK_ROWS
    } else {
        ws.chunk_rows
    };
    let chunks = move || (0..b).step_by(ch).map(move |c0| (c0, ch.min(b - c0)));

    // Clipped surrogate, d L_pi / d logp, and the actor's backward pass, chunk by chunk.
    let (lo, hi) = (1.0 - cfg.ratio_clip, 1.0 + cfg.ratio_clip);
    ws.logp.resize(b, 0.0);
    let mut sur = 0.0f64;
    let mut d_ls = vec![0.0f64; a_dim];
    actor.load(pa, &mut ws.actor);
    for (c0, rows) in chunks() {
        let mean = actor.forward_loaded(&mb.obs[c0 * od..(c0 + rows) * od], &mut ws.actor);
        ws.out.clear();
        ws.out.extend_from_slice(mean);
        let acts = &mb.actions[c0 * a_dim..(c0 + rows) * a_dim];
        log_prob(&ws.out, &ls, acts, &mut ws.logp[c0..c0 + rows]);
        ws.g.resize(rows, 0.0);
        for r in 0..rows {
            let adv = mb.advantages[c0 + r] as f64;
            let rho = libm::exp(ws.logp[c0 + r] - mb.logp_old[c0 + r]);
            let s1 = adv * rho;
            let s2 = adv * rho.clamp(lo, hi);
            if s1 <= s2 {
                sur += s1;
                ws.g[r] = -s1 / bf;
            } else {
                sur += s2;
                // The clipped term's gradient is zero outside the clip range (inside, s1 == s2).
                ws.g[r] = if (lo..=hi).contains(&rho) {
                    -s1 / bf
                } else {
                    0.0
                };
            }
        }
        ws.d_mean.resize(rows * a_dim, 0.0);
        log_prob_backward(&ws.out, &ls, acts, &ws.g, &mut ws.d_mean, &mut d_ls);
        actor.backward(pa, &mut ws.actor, &ws.d_mean, ga);
    }
    let kl = approx_kl(&ws.logp, mb.logp_old);
    let policy = -sur / bf;

    // Entropy: H per element = ½ + ½ ln 2π + log σ; mean over B × A.
    let entropy = if cfg.entropy_loss_scale != 0.0 {
        let h: f64 = ls.iter().map(|&l| entropy_1d(l)).sum::<f64>() / a_dim as f64;
        for d in d_ls.iter_mut() {
            *d += -cfg.entropy_loss_scale / a_dim as f64;
        }
        -cfg.entropy_loss_scale * h
    } else {
        0.0
    };
    for j in 0..a_dim {
        let raw = pl[j] as f64;
        let inside = raw >= cfg.log_std_bounds[0] && raw <= cfg.log_std_bounds[1];
        gl[j] = if inside { d_ls[j] as f32 } else { 0.0 };
    }

    // Value loss, chunk by chunk.
    let mut vsum = 0.0f64;
    critic.load(pc, &mut ws.critic);
    for (c0, rows) in chunks() {
        let v = critic.forward_loaded(&mb.obs[c0 * od..(c0 + rows) * od], &mut ws.critic);
        ws.d_v.resize(rows, 0.0);
        for r in 0..rows {
            let i = c0 + r;
            let (vp, vo, ret) = (v[r] as f64, mb.values_old[i] as f64, mb.returns[i] as f64);
            let (vc, pass) = if cfg.clip_predicted_values {
                let d = vp - vo;
                (
                    vo + d.clamp(-cfg.value_clip, cfg.value_clip),
                    d.abs() <= cfg.value_clip,
                )
            } else {
                (vp, true)
            };
            let e = ret - vc;
            vsum += e * e;
            ws.d_v[r] = if pass {
                (-2.0 * cfg.value_loss_scale * e / bf) as f32
            } else {
                0.0
            };
        }
        critic.backward(pc, &mut ws.critic, &ws.d_v, gc);
    }
    let value = cfg.value_loss_scale * vsum / bf;

    LossParts {
        policy,
        value,
        entropy,
        kl,
    }
}
