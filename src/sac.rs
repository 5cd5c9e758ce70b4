//! SAC as skrl 1.4.3 does it (SPEC §6, research/algo.md §2).

use crate::spec::Validator;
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
    /// Initial learning rate of actor, critics and entropy (paper 3e-2).
    pub learning_rate: f64,
    /// Linear decay of the learning rate to 0 over this many timesteps (paper 1e6); 0 = constant.
    pub lr_decay_timesteps: u64,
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
    /// Log-std clamp [min, max] ([−20, 2]).
    pub log_std_bounds: [f64; 2],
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
            learn_entropy: true,
            initial_entropy: 0.2,
            target_entropy: -4.0,
            grad_norm_clip: 0.0,
            random_timesteps: 0,
            learning_starts: 0,
            tanh_squash: false,
            log_std_bounds: [-20.0, 2.0],
        }
    }
}

impl SacConfig {
    /// Checks ranges and consistency; `at` is the section's dotted path.
    pub fn validate(&self, v: &mut Validator, at: &str) {
        v.int_range(&format!("{at}.num_envs"), self.num_envs as u64, 1, 65535);
        v.int_range(&format!("{at}.timesteps"), self.timesteps, 1, 1_000_000_000);
        let sorted = self.checkpoints.windows(2).all(|w| w[0] < w[1]);
        let inside = self
            .checkpoints
            .iter()
            .all(|&c| c >= 1 && c <= self.timesteps);
        v.check(
            &format!("{at}.checkpoints"),
            !self.checkpoints.is_empty() && sorted && inside,
            format!("{:?}", self.checkpoints),
            format!(
                "a non-empty, strictly increasing list of timesteps in 1..={}",
                self.timesteps
            ),
        );
        v.check(
            &format!("{at}.hidden"),
            !self.hidden.is_empty() && self.hidden.iter().all(|&h| (1..=4096).contains(&h)),
            format!("{:?}", self.hidden),
            "a non-empty list of layer sizes in 1..=4096",
        );
        v.int_range(
            &format!("{at}.buffer_size"),
            self.buffer_size,
            1,
            100_000_000,
        );
        v.int_range(
            &format!("{at}.batch_size"),
            self.batch_size as u64,
            1,
            1 << 20,
        );
        v.int_range(
            &format!("{at}.gradient_steps"),
            self.gradient_steps as u64,
            0,
            1000,
        );
        v.range(&format!("{at}.gamma"), self.gamma, 0.0, 1.0, "");
        v.range(&format!("{at}.polyak"), self.polyak, 0.0, 1.0, "");
        v.range_open_lo(
            &format!("{at}.learning_rate"),
            self.learning_rate,
            0.0,
            1.0,
            "",
        );
        v.positive(&format!("{at}.initial_entropy"), self.initial_entropy, "");
        v.finite(&format!("{at}.target_entropy"), self.target_entropy);
        v.non_negative(&format!("{at}.grad_norm_clip"), self.grad_norm_clip, "");
        let [a, b] = self.log_std_bounds;
        v.check(
            &format!("{at}.log_std_bounds"),
            a < b,
            format!("[{a}, {b}]"),
            "min < max",
        );
    }
}

/// Placeholder until the SAC learner lands.
pub fn run_bench(_json: bool, _quick: bool) -> crate::error::Result<()> {
    Err(crate::error::Error::Usage("bench sac: SAC is not built yet".into()))
}
