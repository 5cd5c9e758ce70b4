//! The PPO training driver: PPO's side of the run writer ([`crate::learn::run`]), over any
//! [`Env`]. One unit of training is one update (PPO iteration).
//!
//! The run folder's files are the run writer's; PPO's content:
//!
//! * `train.csv` — one row per update: `update, env_steps, mean_return, episodes, policy_loss,
//!   value_loss, entropy_loss, kl, learning_rate, std` (see [`UpdateStats`]; `mean_return` and
//!   `std` with [`f6`], losses, KL and learning rate with [`e9`]), then `spec_hash,
//!   crate_version` ([`TrainOptions::spec_hash`], [`crate::base::io::CRATE_VERSION`]).
//! * `checkpoints.csv` — `checkpoint` is the update index k.
//! * `ckpt-<k>.policy` — the deterministic mean-action [`crate::learn::policy::MeanPolicy`]
//!   (with the observation scaler).
//! * `ckpt-<k>.state` — after [`STATE_MAGIC`]: k (u32), the learner (parameters, Adam moments
//!   and step, learning rate, both scalers, episode returns), the batch env's states and
//!   episode counters, then the CSV texts. Noise and shuffle streams are addressed by update
//!   index, so no stream position needs storing.
//! * `timing.csv` — per update: rollout, learn and update seconds and env steps/s.
//!
//! Same env + config + seed ⇒ the same bytes in every file but `timing.csv`, for any thread
//! count, and for a run resumed from any checkpoint (`resume`).

use crate::base::codec::{Reader, Writer};
use crate::base::error::Result;
use crate::base::io::{e9, f6};
use crate::env::batch::VecEnv;
use crate::env::Env;
use crate::learn::policy::MeanPolicy;
use crate::learn::ppo::{PpoConfig, PpoLearner, UpdateStats};
use crate::learn::run::{self, get_envs, put_envs, RunFormat, Step};
use crate::learn::runfolder::{Evaluator, TrainOptions};
use std::time::Instant;

/// Magic of `ckpt-<k>.state`.
pub const STATE_MAGIC: &[u8; 8] = b"DBPPOST1";

/// Header of `train.csv` before its provenance columns ([`crate::base::io::PROVENANCE_HEADER`]).
pub const TRAIN_HEADER: &str =
    "update,env_steps,mean_return,episodes,policy_loss,value_loss,entropy_loss,kl,learning_rate,std";
/// Header of `timing.csv` before its provenance columns.
pub const TIMING_HEADER: &str = "update,env_steps,rollout_s,learn_s,update_s,env_steps_per_s";

/// What a call to [`train_ppo`] did.
#[derive(Clone, Debug, PartialEq)]
pub struct TrainSummary {
    /// The checkpoint resumed from, if any.
    pub resumed_from: Option<u32>,
    /// Updates run by this call.
    pub updates_run: u32,
    /// The last update's statistics (None if no update ran).
    pub last: Option<UpdateStats>,
    /// The run is complete (`done` written, or already there).
    pub complete: bool,
}

/// PPO as the run writer drives it: the learner, its batch env, the last update's statistics.
struct Ppo<'e, E: Env> {
    learner: PpoLearner,
    venv: VecEnv<'e, E>,
    last: Option<UpdateStats>,
}

fn train_row(s: &UpdateStats, prov: &str) -> String {
    format!(
        "{},{},{},{},{},{},{},{},{},{},{prov}\n",
        s.update,
        s.env_steps,
        f6(s.mean_return),
        s.episodes,
        e9(s.policy_loss),
        e9(s.value_loss),
        e9(s.entropy_loss),
        e9(s.kl),
        e9(s.lr),
        f6(s.std)
    )
}

impl<E: Env> run::Learner for Ppo<'_, E> {
    const FORMAT: RunFormat = RunFormat {
        algo: "ppo",
        unit: "update",
        magic: STATE_MAGIC,
        train_header: TRAIN_HEADER,
        timing_header: TIMING_HEADER,
    };

    fn units(&self) -> u64 {
        self.learner.cfg.updates.into()
    }

    fn units_done(&self) -> u64 {
        self.learner.updates_done.into()
    }

    fn is_checkpoint(&self, k: u64) -> bool {
        self.learner
            .cfg
            .checkpoints
            .iter()
            .any(|&c| u64::from(c) == k)
    }

    fn step(&mut self, k: u64, prov: &str) -> Step {
        let t0 = Instant::now();
        let s = self.learner.update(&mut self.venv);
        let secs = t0.elapsed().as_secs_f64();
        let cfg = &self.learner.cfg;
        let batch = cfg.rollout_steps as f64 * cfg.num_envs as f64;
        let timing = format!(
            "{},{},{},{},{},{},{prov}\n",
            k,
            s.env_steps,
            f6(s.rollout_s),
            f6(s.learn_s),
            f6(secs),
            f6(batch / secs.max(1e-9))
        );
        let step = Step {
            rows: Some((train_row(&s, prov), timing)),
            env_steps: s.env_steps,
            message: Some(format!(
                "env steps {} return {:.2} kl {:.4}",
                s.env_steps, s.mean_return, s.kl
            )),
        };
        self.last = Some(s);
        step
    }

    fn mean_policy(&self) -> MeanPolicy {
        self.learner.mean_policy()
    }

    fn put(&self, w: &mut Writer, k: u64) -> Result<()> {
        w.u32(run::index(k)?);
        self.learner.put(w);
        put_envs(w, self.venv.states(), self.venv.episodes())
    }

    fn get(&mut self, r: &mut Reader<'_>, k: u64) -> Result<()> {
        if u64::from(r.u32()?) != k {
            return Err(r.err("checkpoint index does not match the file name"));
        }
        self.learner.get(r)?;
        if u64::from(self.learner.updates_done) != k {
            return Err(r.err("learner update count does not match the checkpoint"));
        }
        let (states, episodes) = get_envs(r, &self.venv)?;
        self.venv.restore(states, episodes);
        Ok(())
    }
}

/// Trains PPO on `env` with `cfg` under master seed `seed`, writing the run folder described
/// in [`crate::learn::run`] and the module docs and calling `evaluator` at each of
/// `cfg.checkpoints`. `cfg` must be valid (`PpoConfig::validate`).
pub fn train_ppo<E: Env>(
    env: &E,
    cfg: &PpoConfig,
    seed: u64,
    opts: &TrainOptions,
    evaluator: &mut Evaluator<'_>,
) -> Result<TrainSummary> {
    let new = || {
        let mut learner = PpoLearner::new(cfg, env.obs_dim(), env.act_dim(), seed);
        learner.set_threads(opts.threads);
        let venv = VecEnv::new(env, cfg.num_envs as usize, seed, opts.threads);
        Ppo {
            learner,
            venv,
            last: None,
        }
    };
    let end = run::train(opts, seed, new, evaluator)?;
    Ok(TrainSummary {
        resumed_from: end.resumed_from,
        updates_run: run::index(end.units_run)?,
        last: end.learner.and_then(|p| p.last),
        complete: end.complete,
    })
}
