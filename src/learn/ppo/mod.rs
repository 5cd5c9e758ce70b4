//! PPO as skrl 1.4.3 does it.
//!
//! [`PpoConfig`] holds every hyperparameter (a bench-spec `[ppo]` section); [`PpoLearner`]
//! collects rollouts over a [`crate::env::batch::VecEnv`] and runs skrl's update; [`algo`] has the
//! pure pieces (GAE, KL-adaptive learning rate, loss and gradient); [`crate::learn::train`] drives a
//! whole run with checkpoints and resume.
//!
//! Divergences from skrl 1.4.3, all deliberate and documented where they are made:
//! reductions (losses, GAE, advantage statistics, KL means, log-probabilities, the scaler's
//! batch mean and variance) are f64 sums in index order where skrl uses f32 tensors;
//! `time_limit_bootstrap` adds `γ·V(final_obs)` (the value of the state the time limit cut)
//! where skrl adds `γ·V(s_t)`; the logged `std` is the policy's after the update, where skrl
//! logs the last minibatch's distribution's, before that minibatch's step (0.9943 vs 0.9946
//! after the fixture's first update). Measured against skrl itself on the same inputs
//! (`tests/fixtures/skrl/ppo`, two updates): every compared quantity within 1e-5 relative,
//! every weight within 0.012·lr.

pub mod algo;
pub mod learner;
pub mod train;

pub use algo::{KlAdaptiveLr, LossParts, Minibatch, ParamLayout};
pub use learner::{LearnTrace, PpoLearner, Rollout, UpdateStats};

use crate::base::validate::Section;
use serde::{Deserialize, Serialize};

/// `[ppo]`: PPO hyperparameters (paper values, skrl 1.4.3 defaults where the paper is silent).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PpoConfig {
    /// Parallel envs (paper 4096).
    pub num_envs: u32,
    /// Rollout length per env per update (paper 256).
    pub rollout_steps: u32,
    /// Updates (PPO iterations) to run (paper 500).
    pub updates: u32,
    /// Updates after which the evaluation runs and a checkpoint is saved
    /// (paper 50, 75, 100, 150, 200, 300, 400, 500).
    pub checkpoints: Vec<u32>,
    /// Hidden layer sizes (paper [256, 128]), ELU.
    pub hidden: Vec<u32>,
    /// Learning epochs per update (skrl 8).
    pub learning_epochs: u32,
    /// Mini-batches per epoch (skrl 2).
    pub mini_batches: u32,
    /// Shuffle the rollout before splitting into mini-batches (skrl 1.4.3: false).
    pub shuffle: bool,
    /// Discount γ (0.99).
    pub gamma: f64,
    /// GAE λ (0.95).
    pub lambda: f64,
    /// Initial learning rate (skrl 1e-3).
    pub learning_rate: f64,
    /// KLAdaptiveLR threshold (paper 0.01); 0 disables the scheduler.
    pub kl_threshold: f64,
    /// KLAdaptiveLR bounds [min, max] (skrl [1e-6, 1e-2]).
    pub lr_bounds: [f64; 2],
    /// KLAdaptiveLR factors: kl_factor 2, lr_factor 1.5.
    pub kl_factor: f64,
    /// Learning-rate multiplier of KLAdaptiveLR (1.5).
    pub lr_factor: f64,
    /// Ratio clip ε (0.2).
    pub ratio_clip: f64,
    /// Value clip (0.2; used only with `clip_predicted_values`).
    pub value_clip: f64,
    /// Clip predicted values (skrl false).
    pub clip_predicted_values: bool,
    /// Global grad-norm clip (skrl 0.5); 0 disables.
    pub grad_norm_clip: f64,
    /// Value loss scale (1.0).
    pub value_loss_scale: f64,
    /// Entropy loss scale (0.0).
    pub entropy_loss_scale: f64,
    /// Initial log-std (0.0).
    pub initial_log_std: f64,
    /// Log-std clamp [min, max] (skrl [−20, 2]).
    pub log_std_bounds: [f64; 2],
    /// Bootstrap truncated episodes: `r += γ·V(final_obs)` on time-limit steps (skrl false;
    /// skrl uses the value of the current state instead of the final observation's).
    pub time_limit_bootstrap: bool,
    /// skrl's `kl_threshold` early stop: leave an epoch's minibatch loop when a minibatch's KL
    /// (before its step) exceeds this (skrl 0 = off).
    pub kl_early_stop: f64,
    /// RunningStandardScaler on observations (true).
    pub state_preprocessor: bool,
    /// RunningStandardScaler on values (true).
    pub value_preprocessor: bool,
}

impl Default for PpoConfig {
    fn default() -> Self {
        PpoConfig {
            num_envs: 4096,
            rollout_steps: 256,
            updates: 500,
            checkpoints: vec![50, 75, 100, 150, 200, 300, 400, 500],
            hidden: vec![256, 128],
            learning_epochs: 8,
            mini_batches: 2,
            shuffle: false,
            gamma: 0.99,
            lambda: 0.95,
            learning_rate: 1e-3,
            kl_threshold: 0.01,
            lr_bounds: [1e-6, 1e-2],
            kl_factor: 2.0,
            lr_factor: 1.5,
            ratio_clip: 0.2,
            value_clip: 0.2,
            clip_predicted_values: false,
            grad_norm_clip: 0.5,
            value_loss_scale: 1.0,
            entropy_loss_scale: 0.0,
            initial_log_std: 0.0,
            log_std_bounds: [-20.0, 2.0],
            time_limit_bootstrap: false,
            kl_early_stop: 0.0,
            state_preprocessor: true,
            value_preprocessor: true,
        }
    }
}

/// The most samples one PPO update may hold (`num_envs × rollout_steps`): 16× the paper's.
pub const MAX_BATCH: u64 = 16 * 4096 * 256;

impl PpoConfig {
    /// Checks ranges and consistency; `at` is the section's dotted path.
    pub fn validate(&self, v: &mut Section) {
        v.int_range("num_envs", self.num_envs as u64, 1, 65535);
        v.int_range("rollout_steps", self.rollout_steps as u64, 1, 100_000);
        v.int_range("updates", self.updates as u64, 1, 1_000_000);
        v.int_range("learning_epochs", self.learning_epochs as u64, 1, 1000);
        let batch = self.num_envs as u64 * self.rollout_steps as u64;
        // The rollout and a mini-batch's activations are held in memory: 16× the paper's batch
        // (4096 × 256) is the stated limit (65535 × 100000 passes the per-field ranges and
        // would abort on allocation).
        v.check(
            "rollout_steps",
            batch <= MAX_BATCH,
            format!(
                "{} (num_envs × rollout_steps = {batch})",
                self.rollout_steps
            ),
            format!("num_envs × rollout_steps <= {MAX_BATCH}"),
        );
        v.check(
            "mini_batches",
            self.mini_batches >= 1 && batch.is_multiple_of(self.mini_batches as u64),
            self.mini_batches,
            format!("must be >= 1 and divide num_envs × rollout_steps = {batch}"),
        );
        let ck: Vec<u64> = self.checkpoints.iter().map(|&c| c as u64).collect();
        v.increasing_in("checkpoints", &ck, self.updates as u64, "updates");
        v.layer_sizes("hidden", &self.hidden);
        v.range("gamma", self.gamma, 0.0, 1.0, "");
        v.range("lambda", self.lambda, 0.0, 1.0, "");
        v.range_open_lo("learning_rate", self.learning_rate, 0.0, 1.0, "");
        v.non_negative("kl_threshold", self.kl_threshold, "");
        let [lo, hi] = self.lr_bounds;
        v.check(
            "lr_bounds",
            lo > 0.0 && lo <= hi && hi <= 1.0,
            format!("[{lo}, {hi}]"),
            "0 < min <= max <= 1",
        );
        v.range_open_lo("kl_factor", self.kl_factor, 0.0, 100.0, "");
        v.range_open_lo("lr_factor", self.lr_factor, 1.0, 100.0, "");
        v.range_open_lo("ratio_clip", self.ratio_clip, 0.0, 10.0, "");
        v.non_negative("value_clip", self.value_clip, "");
        v.non_negative("grad_norm_clip", self.grad_norm_clip, "");
        v.non_negative("value_loss_scale", self.value_loss_scale, "");
        v.non_negative("entropy_loss_scale", self.entropy_loss_scale, "");
        v.non_negative("kl_early_stop", self.kl_early_stop, "");
        let [a, b] = self.log_std_bounds;
        v.check(
            "log_std_bounds",
            a.is_finite() && b.is_finite() && a < b,
            format!("[{a}, {b}]"),
            "finite, min < max",
        );
        v.range("initial_log_std", self.initial_log_std, a, b, "");
    }
}
