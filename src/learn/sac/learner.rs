//! The SAC agent and skrl 1.4.3's gradient step (algo.md §2.2, S-1…S-6 and G-1…G-8).
//!
//! **Randomness** (all addressed, so a resumed run needs no stream position):
//! * exploration noise of env `e` at timestep `t`: `(ActionSample, e, t)`, A normals;
//! * warm-up actions (`t < random_timesteps`): `(RandomAction, e, t)`, A uniforms in [−1, 1);
//! * replay indices of gradient step `g` (0-based, counted over the whole run):
//!   `(ReplaySample, 0, g)`, `batch_size` draws of [`Stream::below`]`(len)`;
//! * the reparameterisation noise of gradient step `g`: `(ActionSample, 65535, g)` (env slot
//!   65535 is never a batch slot), `B·A` normals for the target action (G-3), then `B·A` for
//!   the actor's action (G-5).
//!
//! **Networks**: actor `obs → hidden… → A` plus a log-std vector; critics
//! `obs ‖ action → hidden… → 1`; PyTorch-default init from `(PolicyInit, id, 0)` with id 0 =
//! actor, 1 = Q1, 2 = Q2; targets are hard copies at construction.
//!
//! [`Stream::below`]: crate::base::seed::Stream::below

use super::replay::{Batch, ReplayBuffer};
use super::SacConfig;
use crate::base::codec::{Reader, Writer};
use crate::base::error::Result;
use crate::base::seed::{stream, Component};
use crate::env::batch::VecEnv;
use crate::env::Env;
use crate::learn::policy::{clamp_log_std, log_prob, sample, MeanPolicy};
use crate::nn::par::for_each_row;
use crate::nn::{clip_grad_norm, polyak_update, Adam, Mlp, Workspace};
use std::time::Instant;

/// Env slot of the gradient steps' reparameterisation noise streams.
pub const GRAD_NOISE_SLOT: u32 = 65535;

/// What one gradient step computed.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct GradStats {
    /// `(mean((Q1 − y)²) + mean((Q2 − y)²)) / 2` before the critic step.
    pub critic_loss: f64,
    /// `mean(α·logπ − min(Q1, Q2))` with the updated critics, before the actor step.
    pub actor_loss: f64,
    /// `−mean(log α · (logπ + H̄))` before the entropy step (0 without `learn_entropy`).
    pub entropy_loss: f64,
    /// α after the entropy step.
    pub alpha: f64,
    /// Mean Q1(s, a) of the batch's stored actions before the critic step (what `train.csv`
    /// logs as `q_mean`).
    pub q_mean: f64,
    /// Mean Q1(s, a_π) of the actor step's actions after the critic step: what skrl 1.4.3
    /// logs as "Q-network / Q1 (mean)" (its `critic_1_values` are reassigned by then).
    pub q1_pi_mean: f64,
    /// The actor/critic learning rate used by this step.
    pub lr: f64,
    /// The critic targets `y`.
    pub targets: Vec<f32>,
    /// `logπ(a_π|s)` of the actor step's actions.
    pub logp: Vec<f64>,
}

/// The random draws of one gradient step ([`SacLearner::draws`]).
#[derive(Clone, Debug, PartialEq)]
pub struct Draws {
    /// Replay indices (`batch_size`).
    pub indices: Vec<u64>,
    /// Noise of the target actions (G-3), `B × A`.
    pub eps_next: Vec<f32>,
    /// Noise of the actor's actions (G-5), `B × A`.
    pub eps_pi: Vec<f32>,
}

/// What one timestep (vector env step plus its gradient steps) did.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TimestepStats {
    /// Training episodes that ended at this step.
    pub episodes: u64,
    /// Sum of their undiscounted returns.
    pub return_sum: f64,
    /// The gradient steps' statistics (empty before `learning_starts`).
    pub grads: Vec<GradStats>,
}

/// Wall-clock seconds of the parts of the last [`SacLearner::timestep`] (speed reporting only:
/// no number of a run depends on them).
#[derive(Clone, Copy, Debug, Default)]
pub struct TimestepSeconds {
    /// Copying the observations and choosing the actions (the policy's inference, the noise).
    pub acting: f64,
    /// The env step, the replay write and the episode bookkeeping.
    pub env: f64,
    /// The gradient steps.
    pub learning: f64,
}

/// Steps `venv` with `actions` (`[N × A]`) from observations `obs` (its current ones) and
/// appends the transition row to `replay`: rewards as f32, and the final observation as `s'`
/// where an episode ended. What [`SacLearner::timestep`] stores, and how a compact state's
/// replay is re-derived ([`crate::learn::sac::train`]). `t` is the timestep (the curriculum's
/// progress for the episodes this step starts).
pub(crate) fn step_into_replay<E: Env>(
    venv: &mut VecEnv<'_, E>,
    t: u64,
    obs: &[f32],
    actions: &[f32],
    replay: &mut ReplayBuffer,
) {
    let (n, od) = (venv.len(), venv.env().obs_dim());
    venv.set_progress(t);
    venv.step(actions);
    let mut next = venv.obs().to_vec();
    let fo = venv.final_obs();
    let mut rewards = vec![0.0f32; n];
    let mut term = vec![false; n];
    let mut trunc = vec![false; n];
    for (e, st) in venv.steps().iter().enumerate() {
        rewards[e] = st.reward as f32;
        term[e] = st.terminated;
        trunc[e] = st.truncated;
        if st.terminated || st.truncated {
            next[e * od..(e + 1) * od].copy_from_slice(&fo[e * od..(e + 1) * od]);
        }
    }
    replay.add_row(obs, actions, &rewards, &next, &term, &trunc);
}

/// Magic of the learner section inside `ckpt-<k>.state`.
const LEARNER_MAGIC: &[u8; 8] = b"DBSACLR1";

/// The SAC agent: actor, log-std, twin critics and targets, optimisers, entropy coefficient
/// and bookkeeping.
pub struct SacLearner {
    /// Hyperparameters.
    pub cfg: SacConfig,
    /// Master seed.
    pub seed: u64,
    /// Actor mean network.
    pub actor: Mlp,
    /// State-independent log-std (raw; clamped when used).
    pub log_std: Vec<f32>,
    /// Critic 1.
    pub q1: Mlp,
    /// Critic 2.
    pub q2: Mlp,
    /// Target of critic 1.
    pub q1t: Mlp,
    /// Target of critic 2.
    pub q2t: Mlp,
    /// log α (skrl's `log_entropy_coefficient`).
    pub log_alpha: f32,
    /// α (the initial value until the first entropy step, then `exp(log α)`).
    pub alpha: f32,
    /// Adam of the actor network; shares its step count with `adam_log_std` (one skrl
    /// optimiser over `policy.parameters()`).
    pub adam_actor: Adam,
    /// Adam of the log-std.
    pub adam_log_std: Adam,
    /// Adam of critic 1 (with `adam_q2`, skrl's optimiser over `chain(critic_1, critic_2)`).
    pub adam_q1: Adam,
    /// Adam of critic 2.
    pub adam_q2: Adam,
    /// Adam of log α.
    pub adam_alpha: Adam,
    /// Gradient steps done (the schedulers' step count).
    pub grad_steps: u64,
    /// Timesteps (vector env steps) done.
    pub timesteps: u64,
    /// Running undiscounted return of each env's current episode.
    pub ep_returns: Vec<f64>,
    threads: usize,
    last_seconds: TimestepSeconds,
    ws_a: Workspace,
    ws_q1: Workspace,
    ws_q2: Workspace,
}

fn concat_rows(a: &[f32], da: usize, b: &[f32], db: usize) -> Vec<f32> {
    let rows = a.len() / da;
    let mut out = Vec::with_capacity(rows * (da + db));
    for i in 0..rows {
        out.extend_from_slice(&a[i * da..(i + 1) * da]);
        out.extend_from_slice(&b[i * db..(i + 1) * db]);
    }
    out
}

/// The log-density of tanh-squashed actions as CleanRL: for pre-squash samples `u` with
/// `a = tanh(u)`, `Σ_j [log N(u_j; μ_j, σ_j) − ln(1 − a_j² + 1e-6)]` (action scale 1, bias 0).
pub fn squashed_log_prob(mean: &[f32], log_std: &[f64], u: &[f32], a: &[f32], out: &mut [f64]) {
    log_prob(mean, log_std, u, out);
    let ad = log_std.len();
    for (o, ar) in out.iter_mut().zip(a.chunks_exact(ad)) {
        for &x in ar {
            let x = x as f64;
            *o -= libm::log(1.0 - x * x + 1e-6);
        }
    }
}

/// A policy sample: the Gaussian's mean `mu` (after the optional tanh on the mean), the
/// sample `u = μ + σ·ε`, the action `a` (after the optional squash or clip) and `logπ(a)`.
struct PolicySample {
    mu: Vec<f32>,
    u: Vec<f32>,
    a: Vec<f32>,
    logp: Vec<f64>,
}

impl SacLearner {
    /// A fresh learner (see the module docs for the initialisation streams).
    pub fn new(cfg: &SacConfig, obs_dim: usize, act_dim: usize, seed: u64) -> Self {
        let hidden: Vec<usize> = cfg.hidden.iter().map(|&h| h as usize).collect();
        let actor_sizes = [&[obs_dim][..], &hidden, &[act_dim]].concat();
        let critic_sizes = [&[obs_dim + act_dim][..], &hidden, &[1]].concat();
        let actor = Mlp::new(&actor_sizes, &mut stream(seed, Component::PolicyInit, 0, 0));
        let q1 = Mlp::new(
            &critic_sizes,
            &mut stream(seed, Component::PolicyInit, 1, 0),
        );
        let q2 = Mlp::new(
            &critic_sizes,
            &mut stream(seed, Component::PolicyInit, 2, 0),
        );
        let lr = cfg.learning_rate;
        SacLearner {
            cfg: cfg.clone(),
            seed,
            adam_actor: Adam::new(actor.num_params(), lr),
            adam_log_std: Adam::new(act_dim, lr),
            adam_q1: Adam::new(q1.num_params(), lr),
            adam_q2: Adam::new(q2.num_params(), lr),
            adam_alpha: Adam::new(1, cfg.entropy_learning_rate),
            log_std: vec![cfg.initial_log_std as f32; act_dim],
            q1t: q1.clone(),
            q2t: q2.clone(),
            actor,
            q1,
            q2,
            log_alpha: libm::log(cfg.initial_entropy) as f32,
            alpha: cfg.initial_entropy as f32,
            grad_steps: 0,
            timesteps: 0,
            ep_returns: vec![0.0; cfg.num_envs as usize],
            threads: 1,
            ws_a: Workspace::new(),
            ws_q1: Workspace::new(),
            ws_q2: Workspace::new(),
            last_seconds: TimestepSeconds::default(),
        }
    }

    /// Threads of the network passes (results do not depend on it).
    pub fn set_threads(&mut self, threads: usize) {
        self.threads = threads.max(1);
    }
    /// Observation length.
    pub fn obs_dim(&self) -> usize {
        self.actor.input_dim()
    }
    /// Action length.
    pub fn act_dim(&self) -> usize {
        self.actor.output_dim()
    }
    /// The clamped log-std.
    pub fn clamped_log_std(&self) -> Vec<f64> {
        clamp_log_std(&self.log_std, self.cfg.log_std_bounds)
    }
    /// Mean policy standard deviation `mean(exp(clamped log-std))`.
    pub fn mean_std(&self) -> f64 {
        let ls = self.clamped_log_std();
        ls.iter().map(|&l| libm::exp(l)).sum::<f64>() / ls.len() as f64
    }
    /// The current actor/critic learning rate (before the next gradient step).
    pub fn lr(&self) -> f64 {
        self.cfg.lr_at(self.grad_steps)
    }

    /// The deterministic mean-action policy (no scaler; `tanh` set with `tanh_squash` or
    /// `mean_tanh`).
    pub fn mean_policy(&self) -> MeanPolicy {
        MeanPolicy {
            actor: crate::nn::shape::MlpShape::new(self.actor.sizes()),
            params: self.actor.params().to_vec(),
            scaler: None,
            log_std: self.clamped_log_std(),
            tanh: self.cfg.tanh_squash || self.cfg.mean_tanh,
        }
    }

    /// A sample for the actor's raw outputs `net` (`rows × A`) and noise `eps`: `μ = net`, or
    /// `tanh(net)` with `mean_tanh`; `u = μ + σ·ε`; `a = tanh(u)` with `tanh_squash`,
    /// `clamp(u, −1, 1)` with `clip_actions`, else `u`; `logπ` of `a` (the squash-corrected
    /// density of `u` with `tanh_squash`).
    fn policy_sample(&self, net: &[f32], eps: &[f32]) -> PolicySample {
        let ls = self.clamped_log_std();
        let mu: Vec<f32> = if self.cfg.mean_tanh {
            net.iter().map(|&z| libm::tanhf(z)).collect()
        } else {
            net.to_vec()
        };
        let mut u = vec![0.0f32; mu.len()];
        sample(&mu, &ls, eps, &mut u);
        let rows = mu.len() / ls.len();
        let mut logp = vec![0.0f64; rows];
        let a = if self.cfg.tanh_squash {
            let a: Vec<f32> = u.iter().map(|&x| libm::tanh(x as f64) as f32).collect();
            squashed_log_prob(&mu, &ls, &u, &a, &mut logp);
            a
        } else {
            let a = if self.cfg.clip_actions {
                u.iter().map(|&x| x.clamp(-1.0, 1.0)).collect()
            } else {
                u.clone()
            };
            log_prob(&mu, &ls, &a, &mut logp);
            a
        };
        PolicySample { mu, u, a, logp }
    }

    /// Actions for the batch env at timestep `t` (S-4): uniform in [−1, 1) while
    /// `t < random_timesteps`, else a stochastic policy sample.
    pub fn explore_actions(&self, obs: &[f32], t: u64) -> Vec<f32> {
        let ad = self.act_dim();
        let n = obs.len() / self.obs_dim();
        let mut out = vec![0.0f32; n * ad];
        // Each env's row from its own stream: the rows are drawn on the team.
        if t < self.cfg.random_timesteps {
            for_each_row(self.threads, &mut out, ad, |e, row| {
                let mut s = stream(self.seed, Component::RandomAction, e as u32, t);
                for x in row {
                    *x = s.range_f32(-1.0, 1.0);
                }
            });
            return out;
        }
        let mut mean = vec![0.0f32; n * ad];
        self.actor.infer(obs, n, &mut mean, self.threads);
        let mut eps = vec![0.0f32; n * ad];
        for_each_row(self.threads, &mut eps, ad, |e, row| {
            stream(self.seed, Component::ActionSample, e as u32, t).fill_normal_f32(row);
        });
        self.policy_sample(&mean, &eps).a
    }

    /// One timestep (S-4…S-6): act, step `venv`, record the transition, and run
    /// `gradient_steps` gradient steps if `t ≥ learning_starts`.
    pub fn timestep<E: Env>(
        &mut self,
        venv: &mut VecEnv<'_, E>,
        replay: &mut ReplayBuffer,
    ) -> TimestepStats {
        let t = self.timesteps;
        let t0 = Instant::now();
        let obs = venv.obs().to_vec();
        let actions = self.explore_actions(&obs, t);
        let t1 = Instant::now();
        step_into_replay(venv, t, &obs, &actions, replay);
        let mut stats = TimestepStats::default();
        for (e, st) in venv.steps().iter().enumerate() {
            self.ep_returns[e] += st.reward;
            if st.terminated || st.truncated {
                stats.episodes += 1;
                stats.return_sum += self.ep_returns[e];
                self.ep_returns[e] = 0.0;
            }
        }
        self.timesteps += 1;
        let t2 = Instant::now();
        if t >= self.cfg.learning_starts {
            for _ in 0..self.cfg.gradient_steps {
                stats.grads.push(self.gradient_step(replay));
            }
        }
        self.last_seconds = TimestepSeconds {
            acting: (t1 - t0).as_secs_f64(),
            env: (t2 - t1).as_secs_f64(),
            learning: t2.elapsed().as_secs_f64(),
        };
        stats
    }

    /// How long the parts of the last [`SacLearner::timestep`] took.
    pub fn last_timestep_seconds(&self) -> TimestepSeconds {
        self.last_seconds
    }

    /// The draws of the next gradient step (G-1, see the module docs): `batch_size` replay
    /// indices below `replay.len()`, then the target-action and actor-action noise.
    pub fn draws(&self, replay: &ReplayBuffer) -> Draws {
        let b = self.cfg.batch_size as usize;
        let ad = self.act_dim();
        let g = self.grad_steps;
        let len = replay.len() as u64;
        let mut s = stream(self.seed, Component::ReplaySample, 0, g);
        let indices: Vec<u64> = (0..b).map(|_| s.below(len)).collect();
        let mut eps = vec![0.0f32; 2 * b * ad];
        stream(self.seed, Component::ActionSample, GRAD_NOISE_SLOT, g).fill_normal_f32(&mut eps);
        let eps_pi = eps.split_off(b * ad);
        Draws {
            indices,
            eps_next: eps,
            eps_pi,
        }
    }

    /// One gradient step on a batch sampled from `replay` (G-1), with the addressed noise.
    pub fn gradient_step(&mut self, replay: &ReplayBuffer) -> GradStats {
        let d = self.draws(replay);
        let batch = replay.gather(&d.indices);
        self.gradient_step_on(&batch, &d.eps_next, &d.eps_pi)
    }

    /// The critic targets (G-3) for `batch` with target-action noise `eps_next` (`B × A`):
    /// `y = r + γ·(min(Q1t, Q2t)(s', a') − α·logπ(a'|s'))`, and `y = r` where the target is
    /// masked (`terminated`, or `truncated` unless `truncation_bootstrap`).
    pub fn targets(&self, batch: &Batch, eps_next: &[f32]) -> Vec<f32> {
        let (od, ad) = (self.obs_dim(), self.act_dim());
        let b = batch.rewards.len();
        let mut mean = vec![0.0f32; b * ad];
        self.actor
            .infer(&batch.next_obs, b, &mut mean, self.threads);
        let ps = self.policy_sample(&mean, eps_next);
        let x = concat_rows(&batch.next_obs, od, &ps.a, ad);
        let (mut t1, mut t2) = (vec![0.0f32; b], vec![0.0f32; b]);
        self.q1t.infer(&x, b, &mut t1, self.threads);
        self.q2t.infer(&x, b, &mut t2, self.threads);
        let alpha = self.alpha as f64;
        (0..b)
            .map(|i| {
                let masked =
                    batch.terminated[i] || (batch.truncated[i] && !self.cfg.truncation_bootstrap);
                let r = batch.rewards[i] as f64;
                if masked {
                    r as f32
                } else {
                    let q = t1[i].min(t2[i]) as f64 - alpha * ps.logp[i];
                    (r + self.cfg.gamma * q) as f32
                }
            })
            .collect()
    }

    /// One gradient step on a given batch (G-3…G-8) with the target-action noise `eps_next`
    /// and the actor-action noise `eps_pi` (each `B × A`).
    pub fn gradient_step_on(
        &mut self,
        batch: &Batch,
        eps_next: &[f32],
        eps_pi: &[f32],
    ) -> GradStats {
        let (od, ad) = (self.obs_dim(), self.act_dim());
        let b = batch.rewards.len();
        let th = self.threads;
        let lr = self.lr();
        let inv_b = 1.0 / b as f64;

        // G-3: targets.
        let y = self.targets(batch, eps_next);

        // G-4: critic update, L_Q = (mean((Q1 − y)²) + mean((Q2 − y)²)) / 2.
        let x = concat_rows(&batch.obs, od, &batch.actions, ad);
        let (n1, n2) = (self.q1.num_params(), self.q2.num_params());
        let mut gc = vec![0.0f32; n1 + n2];
        let (mut l1, mut l2, mut q_sum) = (0.0f64, 0.0f64, 0.0f64);
        {
            let q = self.q1.forward(&mut self.ws_q1, &x, b, th);
            let d: Vec<f32> = q
                .iter()
                .zip(&y)
                .map(|(&q, &y)| {
                    let e = q as f64 - y as f64;
                    l1 += e * e;
                    q_sum += q as f64;
                    (e * inv_b) as f32
                })
                .collect();
            self.q1
                .backward(&mut self.ws_q1, &d, &mut gc[..n1], None, th);
        }
        {
            let q = self.q2.forward(&mut self.ws_q2, &x, b, th);
            let d: Vec<f32> = q
                .iter()
                .zip(&y)
                .map(|(&q, &y)| {
                    let e = q as f64 - y as f64;
                    l2 += e * e;
                    (e * inv_b) as f32
                })
                .collect();
            self.q2
                .backward(&mut self.ws_q2, &d, &mut gc[n1..], None, th);
        }
        let critic_loss = (l1 * inv_b + l2 * inv_b) / 2.0;
        if self.cfg.grad_norm_clip > 0.0 {
            clip_grad_norm(&mut gc, self.cfg.grad_norm_clip as f32);
        }
        self.adam_q1.set_lr(lr);
        self.adam_q2.set_lr(lr);
        self.adam_q1.step(self.q1.params_mut(), &gc[..n1]);
        self.adam_q2.step(self.q2.params_mut(), &gc[n1..]);

        // G-5: actor update, L_π = mean(α·logπ − min(Q1, Q2)(s, a_π)), updated critics.
        let mean = self
            .actor
            .forward(&mut self.ws_a, &batch.obs, b, th)
            .to_vec();
        let ps = self.policy_sample(&mean, eps_pi);
        let xa = concat_rows(&batch.obs, od, &ps.a, ad);
        let qa1 = self.q1.forward(&mut self.ws_q1, &xa, b, th).to_vec();
        let qa2 = self.q2.forward(&mut self.ws_q2, &xa, b, th).to_vec();
        let alpha = self.alpha as f64;
        let mut actor_loss = 0.0f64;
        let (mut d1, mut d2) = (vec![0.0f32; b], vec![0.0f32; b]);
        let neg = -inv_b as f32;
        for i in 0..b {
            let q1_min = qa1[i] <= qa2[i];
            let qmin = if q1_min { qa1[i] } else { qa2[i] };
            actor_loss += alpha * ps.logp[i] - qmin as f64;
            if q1_min {
                d1[i] = neg;
            } else {
                d2[i] = neg;
            }
        }
        actor_loss *= inv_b;
        let mut scratch = vec![0.0f32; n1.max(n2)];
        let mut dx1 = vec![0.0f32; b * (od + ad)];
        let mut dx2 = vec![0.0f32; b * (od + ad)];
        self.q1
            .backward(&mut self.ws_q1, &d1, &mut scratch[..n1], Some(&mut dx1), th);
        self.q2
            .backward(&mut self.ws_q2, &d2, &mut scratch[..n2], Some(&mut dx2), th);
        let ls = self.clamped_log_std();
        let sd: Vec<f64> = ls.iter().map(|&l| libm::exp(l) as f32 as f64).collect();
        let mut dmean = vec![0.0f32; b * ad];
        // ∂L/∂log σ_j: −α from the α·logπ term (closed form of the reparameterised Gaussian
        // log-density, −1 per row and dimension, times α/B, summed over rows), plus the
        // action path.
        let mut dls = vec![-alpha; ad];
        let inv_var: Vec<f64> = ls.iter().map(|&l| libm::exp(-2.0 * l)).collect();
        for i in 0..b {
            for j in 0..ad {
                let k = i * ad + j;
                let da = (dx1[i * (od + ad) + od + j] + dx2[i * (od + ad) + od + j]) as f64;
                let u = ps.u[k];
                let mut dm = if self.cfg.tanh_squash {
                    let a = ps.a[k] as f64;
                    let s = 1.0 - a * a;
                    let du = da * s + alpha * inv_b * 2.0 * a * s / (s + 1e-6);
                    dls[j] += du * sd[j] * eps_pi[k] as f64;
                    du
                } else if self.cfg.clip_actions && !(-1.0..=1.0).contains(&u) {
                    // Outside the bounds the clamp cuts the sample's path: only the density of
                    // the clipped action depends on μ and σ.
                    let d = ps.a[k] as f64 - ps.mu[k] as f64;
                    dls[j] += alpha * inv_b * d * d * inv_var[j];
                    alpha * inv_b * d * inv_var[j]
                } else {
                    dls[j] += da * sd[j] * eps_pi[k] as f64;
                    da
                };
                if self.cfg.mean_tanh {
                    let m = ps.mu[k] as f64;
                    dm *= 1.0 - m * m;
                }
                dmean[k] = dm as f32;
            }
        }
        let [lo, hi] = self.cfg.log_std_bounds;
        let na = self.actor.num_params();
        let mut gp = vec![0.0f32; na + ad];
        self.actor
            .backward(&mut self.ws_a, &dmean, &mut gp[..na], None, th);
        for j in 0..ad {
            let raw = self.log_std[j] as f64;
            gp[na + j] = if raw >= lo && raw <= hi {
                dls[j] as f32
            } else {
                0.0
            };
        }
        if self.cfg.grad_norm_clip > 0.0 {
            clip_grad_norm(&mut gp, self.cfg.grad_norm_clip as f32);
        }
        self.adam_actor.set_lr(lr);
        self.adam_log_std.set_lr(lr);
        self.adam_actor.step(self.actor.params_mut(), &gp[..na]);
        self.adam_log_std.step(&mut self.log_std, &gp[na..]);

        // G-6: entropy, L_α = −mean(log α · (logπ + H̄)), reusing G-5's logπ.
        let mut entropy_loss = 0.0;
        if self.cfg.learn_entropy {
            let h = self.cfg.target_entropy;
            let m = ps.logp.iter().map(|&l| l + h).sum::<f64>() * inv_b;
            entropy_loss = -(self.log_alpha as f64) * m;
            let mut la = [self.log_alpha];
            self.adam_alpha.step(&mut la, &[(-m) as f32]);
            self.log_alpha = la[0];
            self.alpha = libm::expf(self.log_alpha);
        }

        // G-7: polyak, θt ← θt·(1 − τ) + τ·θ.
        let tau = self.cfg.polyak as f32;
        polyak_update(self.q1t.params_mut(), self.q1.params(), tau);
        polyak_update(self.q2t.params_mut(), self.q2.params(), tau);

        // G-8: schedulers (the rate is a function of the step count).
        self.grad_steps += 1;
        GradStats {
            critic_loss,
            actor_loss,
            entropy_loss,
            alpha: self.alpha as f64,
            q_mean: q_sum * inv_b,
            q1_pi_mean: qa1.iter().map(|&q| q as f64).sum::<f64>() * inv_b,
            lr,
            targets: y,
            logp: ps.logp,
        }
    }

    pub(crate) fn put(&self, w: &mut Writer) {
        w.magic(LEARNER_MAGIC);
        w.str(&self.cfg.canonical_json());
        w.u64(self.seed);
        w.u64s(
            &self
                .actor
                .sizes()
                .iter()
                .map(|&s| s as u64)
                .collect::<Vec<_>>(),
        );
        for net in [&self.actor, &self.q1, &self.q2, &self.q1t, &self.q2t] {
            w.f32s(net.params());
        }
        w.f32s(&self.log_std);
        for a in [
            &self.adam_actor,
            &self.adam_log_std,
            &self.adam_q1,
            &self.adam_q2,
            &self.adam_alpha,
        ] {
            w.f32s(a.m());
            w.f32s(a.v());
            w.u64(a.t());
        }
        w.f32s(&[self.log_alpha, self.alpha]);
        w.u64(self.grad_steps);
        w.u64(self.timesteps);
        w.f64s(&self.ep_returns);
    }

    /// Restores what `put` wrote into a learner built with the same config, dims and seed
    /// (checked).
    pub(crate) fn get(&mut self, r: &mut Reader) -> Result<()> {
        let mut magic = [0u8; 8];
        for m in magic.iter_mut() {
            *m = r.u8()?;
        }
        if &magic != LEARNER_MAGIC {
            return Err(r.err("bad SAC learner section"));
        }
        if r.string()? != self.cfg.canonical_json() {
            return Err(r.err("checkpoint was written with a different [sac] config"));
        }
        if r.u64()? != self.seed {
            return Err(r.err("checkpoint was written with a different seed"));
        }
        let sizes: Vec<usize> = r.u64s()?.into_iter().map(|s| s as usize).collect();
        if sizes != self.actor.sizes() {
            return Err(r.err("checkpoint network sizes differ"));
        }
        for net in [
            &mut self.actor,
            &mut self.q1,
            &mut self.q2,
            &mut self.q1t,
            &mut self.q2t,
        ] {
            let p = r.f32s()?;
            if p.len() != net.num_params() {
                return Err(r.err("parameter count differs"));
            }
            net.params_mut().copy_from_slice(&p);
        }
        let ls = r.f32s()?;
        if ls.len() != self.log_std.len() {
            return Err(r.err("log-std length differs"));
        }
        self.log_std = ls;
        for a in [
            &mut self.adam_actor,
            &mut self.adam_log_std,
            &mut self.adam_q1,
            &mut self.adam_q2,
            &mut self.adam_alpha,
        ] {
            let (m, v, t) = (r.f32s()?, r.f32s()?, r.u64()?);
            if m.len() != a.len() || v.len() != a.len() {
                return Err(r.err("optimiser state length differs"));
            }
            let (b1, b2, eps) = a.hyper();
            *a = Adam::from_state(a.lr(), b1, b2, eps, t, m, v).expect("lengths checked");
        }
        let la = r.f32s()?;
        if la.len() != 2 {
            return Err(r.err("bad entropy coefficient"));
        }
        (self.log_alpha, self.alpha) = (la[0], la[1]);
        self.grad_steps = r.u64()?;
        self.timesteps = r.u64()?;
        let er = r.f64s()?;
        if er.len() != self.ep_returns.len() {
            return Err(r.err("env count differs"));
        }
        self.ep_returns = er;
        Ok(())
    }
}
