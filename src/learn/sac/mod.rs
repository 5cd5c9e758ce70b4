//! SAC as skrl 1.4.3 does it.
//!
//! [`SacConfig`] holds every hyperparameter (a bench-spec `[sac]` section); [`SacLearner`]
//! holds the actor (Gaussian, state-independent clamped log-std, skrl's `GaussianMixin`), the
//! twin critics `Q(s, a)` and their targets, the optimisers and the entropy coefficient, and
//! runs skrl's gradient step (critics → actor → entropy → polyak → schedulers);
//! [`ReplayBuffer`] is skrl's `RandomMemory(replacement=True)`; [`crate::learn::sac::train`] drives a
//! whole run with checkpoints and resume; [`bench`](mod@bench) measures gradient steps per second.
//!
//! Deliberate divergences from skrl 1.4.3 (each documented where it is made): per-sample
//! reductions (losses, log-probabilities, targets) in f64 where skrl uses f32 tensors; the
//! reparameterised log-probability gradient w.r.t. the log-std uses its closed form (−1 per
//! dimension and row) instead of autograd's two rounding-affected terms; the stored next
//! observation of a finished episode is the final observation (skrl stores the reset one; it
//! is masked out either way unless `truncation_bootstrap`); `torch.min` ties route the
//! gradient to Q1; the logged `q_mean` is Q1 of the replayed actions before the critic step,
//! where skrl's "Q1 (mean)" is Q1 of the actor's actions after it ([`GradStats::q1_pi_mean`]
//! is skrl's). Measured against skrl itself on the same inputs (`tests/fixtures/skrl/sac`,
//! ten gradient steps at lr 3e-2): losses, targets, log-probabilities, α and log-std within
//! 2e-6 relative, every weight within 0.002·lr.

pub mod learner;
pub mod replay;
pub mod train;

pub use learner::{Draws, GradStats, SacLearner, TimestepSeconds, TimestepStats};
pub use replay::{Batch, ReplayBuffer};

use crate::base::validate::Section;
use serde::{Deserialize, Serialize};

/// `[sac]`: SAC hyperparameters (paper values, skrl 1.4.3 defaults where the paper is silent).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SacConfig {
    /// Parallel envs (paper: not stated; default 4096 as PPO).
    pub num_envs: u32,
    /// Total timesteps (vectorised env steps; paper 650k).
    pub timesteps: u64,
    /// Timesteps after which the evaluation runs and a checkpoint is saved.
    pub checkpoints: Vec<u64>,
    /// Hidden layer sizes ([256, 128]), ELU.
    pub hidden: Vec<u32>,
    /// Replay buffer capacity in transitions (1e6).
    pub buffer_size: u64,
    /// Batch size (paper 512).
    pub batch_size: u32,
    /// Gradient steps per vectorised env step (1).
    pub gradient_steps: u32,
    /// Discount γ (0.99).
    pub gamma: f64,
    /// Polyak τ (0.005).
    pub polyak: f64,
    /// Initial learning rate of the actor and the critics (paper 3e-2; skrl's
    /// `actor_learning_rate` and `critic_learning_rate`).
    pub learning_rate: f64,
    /// Linear decay of the actor and critic learning rates to 0 over this many scheduler steps
    /// (paper 1e6); 0 = constant. skrl steps its schedulers once per gradient step, so this
    /// counts gradient steps (= timesteps at `gradient_steps = 1`): the rate of gradient step
    /// `g` (0-based) is `learning_rate · max(0, 1 − g / lr_decay_timesteps)`.
    pub lr_decay_timesteps: u64,
    /// Learning rate of log α (skrl `entropy_learning_rate` 1e-3; never scheduled, as skrl).
    pub entropy_learning_rate: f64,
    /// Learn the entropy coefficient (true).
    pub learn_entropy: bool,
    /// Initial entropy coefficient α (0.2).
    pub initial_entropy: f64,
    /// Target entropy (−4 = −act_dim).
    pub target_entropy: f64,
    /// Global grad-norm clip (skrl 0 = off).
    pub grad_norm_clip: f64,
    /// Uniform random actions for the first timesteps (skrl 0).
    pub random_timesteps: u64,
    /// No updates before this many timesteps (skrl 0).
    pub learning_starts: u64,
    /// Squash actions with tanh and correct the log-prob (CleanRL; skrl false).
    pub tanh_squash: bool,
    /// A tanh on the actor's output: the Gaussian's mean is `tanh(net(s))`, samples are not
    /// squashed and the log-density is the plain Gaussian's (skrl's SAC examples, e.g.
    /// `torch_gymnasium_pendulum_sac.py`; false = the paper's linear mean). Left out of the
    /// spec hash and the checkpoint config while false ([`SacConfig::canonical_json`]).
    pub mean_tanh: bool,
    /// skrl's `clip_actions=True`: every policy sample is clamped to the action bounds [−1, 1]
    /// before it is stored, fed to the critics and scored by the log-density, with
    /// `torch.clamp`'s gradient (1 inside the bounds, bounds included; 0 outside). false = skrl's
    /// default, where only the env clips. Left out of the spec hash and the checkpoint config
    /// while false ([`SacConfig::canonical_json`]).
    pub clip_actions: bool,
    /// Log-std clamp [min, max] ([−20, 2]).
    pub log_std_bounds: [f64; 2],
    /// Initial value of the state-independent log-std (skrl instantiators: 0).
    pub initial_log_std: f64,
    /// Bootstrap through time-limit truncation: target mask `terminated` only, with the final
    /// observation as next state (CleanRL, skrl 2.0). false = skrl 1.4.3: `terminated |
    /// truncated` stops bootstrapping.
    pub truncation_bootstrap: bool,
    /// Timesteps per `train.csv` row (and `timing.csv` row); the last timestep always gets one.
    pub log_interval: u64,
    /// How many of the newest `ckpt-<k>.state` files to keep (each holds the replay buffer);
    /// 0 = keep all. Resume needs only the newest.
    pub keep_states: u32,
}

impl Default for SacConfig {
    fn default() -> Self {
        SacConfig {
            num_envs: 4096,
            timesteps: 650_000,
            checkpoints: vec![50_000, 100_000, 200_000, 300_000, 400_000, 500_000, 650_000],
            hidden: vec![256, 128],
            buffer_size: 1_000_000,
            batch_size: 512,
            gradient_steps: 1,
            gamma: 0.99,
            polyak: 0.005,
            learning_rate: 3e-2,
            lr_decay_timesteps: 1_000_000,
            entropy_learning_rate: 1e-3,
            learn_entropy: true,
            initial_entropy: 0.2,
            target_entropy: -4.0,
            grad_norm_clip: 0.0,
            random_timesteps: 0,
            learning_starts: 0,
            tanh_squash: false,
            mean_tanh: false,
            clip_actions: false,
            log_std_bounds: [-20.0, 2.0],
            initial_log_std: 0.0,
            truncation_bootstrap: false,
            log_interval: 1000,
            keep_states: 1,
        }
    }
}

impl SacConfig {
    /// Checks ranges and consistency; `at` is the section's dotted path.
    pub fn validate(&self, v: &mut Section) {
        v.int_range("num_envs", self.num_envs as u64, 1, 65535);
        v.int_range("timesteps", self.timesteps, 1, 1_000_000_000);
        v.increasing_in(
            "checkpoints",
            &self.checkpoints,
            self.timesteps,
            "timesteps",
        );
        v.layer_sizes("hidden", &self.hidden);
        v.int_range("buffer_size", self.buffer_size, 1, 100_000_000);
        v.int_range("batch_size", self.batch_size as u64, 1, 1 << 20);
        v.int_range("gradient_steps", self.gradient_steps as u64, 0, 1000);
        v.range("gamma", self.gamma, 0.0, 1.0, "");
        v.range("polyak", self.polyak, 0.0, 1.0, "");
        v.range_open_lo("learning_rate", self.learning_rate, 0.0, 1.0, "");
        v.check(
            "buffer_size",
            self.buffer_size >= self.num_envs as u64,
            self.buffer_size,
            format!(
                "at least num_envs = {} (the buffer holds buffer_size / num_envs rows of all envs)",
                self.num_envs
            ),
        );
        v.non_negative("entropy_learning_rate", self.entropy_learning_rate, "");
        v.int_range("log_interval", self.log_interval, 1, 1 << 40);
        v.positive("initial_entropy", self.initial_entropy, "");
        v.finite("target_entropy", self.target_entropy);
        v.non_negative("grad_norm_clip", self.grad_norm_clip, "");
        let [a, b] = self.log_std_bounds;
        v.check(
            "log_std_bounds",
            a.is_finite() && b.is_finite() && a < b,
            format!("[{a}, {b}]"),
            "finite, min < max",
        );
        v.range("initial_log_std", self.initial_log_std, a, b, "");
        v.check(
            "mean_tanh",
            !(self.mean_tanh && self.tanh_squash),
            self.mean_tanh,
            "true only with tanh_squash = false (a tanh on the mean or on the sample, not both)",
        );
        v.check(
            "clip_actions",
            !(self.clip_actions && self.tanh_squash),
            self.clip_actions,
            "true only with tanh_squash = false (squashed samples are already inside the bounds)",
        );
    }

    /// The section as the spec hash and the checkpoint's config check see it: its JSON with
    /// `mean_tanh` and `clip_actions` left out while false, so the specs without them keep
    /// the hashes and checkpoints they had before those options existed.
    pub fn canonical_json(&self) -> String {
        strip_off_options(&serde_json::to_string(self).expect("config serialises"))
    }

    /// The replay buffer's rows (`buffer_size / num_envs`, skrl's `memory_size`).
    pub fn buffer_rows(&self) -> usize {
        (self.buffer_size / self.num_envs.max(1) as u64).max(1) as usize
    }

    /// The actor and critic learning rate before gradient step `g` (0-based).
    pub fn lr_at(&self, g: u64) -> f64 {
        if self.lr_decay_timesteps == 0 {
            self.learning_rate
        } else {
            self.learning_rate * (1.0 - g as f64 / self.lr_decay_timesteps as f64).max(0.0)
        }
    }
}

/// Removes the `"mean_tanh":false` and `"clip_actions":false` members from JSON that holds a
/// serialised [`SacConfig`] (both keys are unique to it).
pub fn strip_off_options(json: &str) -> String {
    json.replace(",\"mean_tanh\":false", "")
        .replace(",\"clip_actions\":false", "")
}
