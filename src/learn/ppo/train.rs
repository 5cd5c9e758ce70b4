//! The PPO training driver: a run folder with checkpoints, resume and CSVs, over any [`Env`].
//!
//! Files written under `out_dir` (every write atomic, via [`write_atomic`]):
//!
//! * `train.csv` — one row per update: `update, env_steps, mean_return, episodes, policy_loss,
//!   value_loss, entropy_loss, kl, learning_rate, std, spec_hash, crate_version` (see
//!   [`UpdateStats`]; `mean_return` and `std` with [`f6`], losses, KL and learning rate with
//!   [`e9`]; the last two from [`TrainOptions::spec_hash`] and [`crate::base::io::CRATE_VERSION`]).
//! * `checkpoints.csv` — one row per checkpoint: `checkpoint, env_steps`, then the evaluator's
//!   columns in the order it returns them. `checkpoint` is the update index k.
//! * `ckpt-<k>.policy` — the deterministic mean-action [`MeanPolicy`] (load with
//!   [`MeanPolicy::load`]).
//! * `ckpt-<k>.state` — everything needed to resume byte-identically: the learner (parameters,
//!   Adam moments and step, learning rate, both scalers, episode returns), the batch env's
//!   states and episode counters, and the text of `train.csv` and `checkpoints.csv` up to
//!   update k. Noise and shuffle
//!   streams are addressed by update index, so no stream position needs storing.
//! * `timing.csv` — per update: wall-clock seconds and env steps/s, then `spec_hash,
//!   crate_version` (the only file that differs between identical runs).
//! * `done` — written last; its presence marks a complete run ([`is_complete`]); it repeats
//!   `run.id`.
//! * `run.id`, `.lock`, `spec.toml` — the folder's identity and lock ([`crate::learn::runfolder`]),
//!   and the effective spec when the run has one ([`TrainOptions::spec_toml`]).
//!
//! Same env + config + seed ⇒ the same bytes in every file but `timing.csv`, for any thread
//! count, and for a run resumed from any checkpoint (`resume`).

use crate::base::codec::{get_value, put_value, Reader, Writer};
use crate::base::error::{Error, Result};
use crate::base::io::{e9, f6, write_atomic, PROVENANCE_HEADER};
use crate::env::batch::VecEnv;
use crate::env::Env;
use crate::learn::ppo::{PpoConfig, PpoLearner, UpdateStats};
use crate::learn::runfolder::{
    checkpoint_path, mark_complete, newest_intact_state, prepare_run_dir, remove_resume_points,
    Evaluator, RunId, TrainOptions,
};
use std::path::Path;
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

struct Texts {
    train: String,
    checkpoints: String,
    timing: String,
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

fn save_state<E: Env>(
    path: &Path,
    k: u32,
    learner: &PpoLearner,
    venv: &VecEnv<'_, E>,
    t: &Texts,
) -> Result<()> {
    let mut w = Writer::default();
    w.magic(STATE_MAGIC);
    w.u32(k);
    learner.put(&mut w);
    w.u64(venv.len() as u64);
    for s in venv.states() {
        put_value(&mut w, s)?;
    }
    w.u64s(venv.episodes());
    w.str(&t.train);
    w.str(&t.checkpoints);
    crate::base::io::write_durable(path, &w.finish())
}

fn load_state<E: Env>(
    path: &Path,
    k: u32,
    learner: &mut PpoLearner,
    venv: &mut VecEnv<'_, E>,
) -> Result<Texts> {
    let bytes = std::fs::read(path).map_err(|source| Error::Read {
        path: path.to_path_buf(),
        source,
    })?;
    let mut r = Reader::new(&bytes, path, STATE_MAGIC)?;
    if r.u32()? != k {
        return Err(r.err("checkpoint index does not match the file name"));
    }
    learner.get(&mut r)?;
    if learner.updates_done != k {
        return Err(r.err("learner update count does not match the checkpoint"));
    }
    let n = r.u64()? as usize;
    if n != venv.len() {
        return Err(r.err("env count differs"));
    }
    let mut states = Vec::with_capacity(n);
    for _ in 0..n {
        let s = get_value::<E::State>(&mut r)?;
        if let Err(m) = venv.env().check_state(&s) {
            return Err(r.err(&format!("env {} of the batch: {m}", states.len())));
        }
        states.push(s);
    }
    let episodes = r.u64s()?;
    if episodes.len() != n {
        return Err(r.err("episode counter count differs"));
    }
    if episodes
        .iter()
        .any(|&e| e >= crate::base::seed::MAX_EPISODES)
    {
        return Err(r.err("an episode counter is past the seed streams' 2^40 episodes"));
    }
    venv.restore(states, episodes);
    let (train, checkpoints) = (r.string()?, r.string()?);
    if train.lines().next() != Some(format!("{TRAIN_HEADER},{PROVENANCE_HEADER}").as_str()) {
        return Err(r.err(
            "its train.csv has other columns than this version writes (an older ductbench \
             wrote it): start the run again in a new folder",
        ));
    }
    r.end()?;
    // timing.csv is not part of the state (it differs between runs): keep what is on disk up
    // to update k.
    let old = std::fs::read_to_string(path.with_file_name("timing.csv")).unwrap_or_default();
    let mut timing = format!("{TIMING_HEADER},{PROVENANCE_HEADER}\n");
    for line in old.lines().skip(1) {
        match line.split(',').next().and_then(|u| u.parse::<u32>().ok()) {
            Some(u) if u <= k => {
                timing.push_str(line);
                timing.push('\n');
            }
            _ => {}
        }
    }
    Ok(Texts {
        train,
        checkpoints,
        timing,
    })
}

/// Trains PPO on `env` with `cfg` under master seed `seed`, writing the run directory described
/// in the module docs and calling `evaluator` at each of `cfg.checkpoints`. `cfg` must be
/// valid (`PpoConfig::validate`).
pub fn train_ppo<E: Env>(
    env: &E,
    cfg: &PpoConfig,
    seed: u64,
    opts: &TrainOptions,
    evaluator: &mut Evaluator<'_>,
) -> Result<TrainSummary> {
    let dir = &opts.out_dir;
    let id = RunId::new(&opts.spec_hash, seed, "ppo");
    let (existing, _lock) = prepare_run_dir(opts, &id)?;
    let Some(existing) = existing else {
        return Ok(TrainSummary {
            resumed_from: None,
            updates_run: 0,
            last: None,
            complete: true,
        });
    };

    let mut learner = PpoLearner::new(cfg, env.obs_dim(), env.act_dim(), seed);
    learner.set_threads(opts.threads);
    let mut venv = VecEnv::new(env, cfg.num_envs as usize, seed, opts.threads);
    let prov = crate::base::io::provenance(&opts.spec_hash);
    let mut texts = Texts {
        train: format!("{TRAIN_HEADER},{PROVENANCE_HEADER}\n"),
        checkpoints: String::new(),
        timing: format!("{TIMING_HEADER},{PROVENANCE_HEADER}\n"),
    };
    let mut resumed_from = None;
    if let Some(k) = newest_intact_state(dir, &existing, STATE_MAGIC) {
        texts = load_state(
            &checkpoint_path(dir, k, "state"),
            k,
            &mut learner,
            &mut venv,
        )?;
        resumed_from = Some(k);
        write_atomic(&dir.join("train.csv"), texts.train.as_bytes())?;
        write_atomic(&dir.join("checkpoints.csv"), texts.checkpoints.as_bytes())?;
        write_atomic(&dir.join("timing.csv"), texts.timing.as_bytes())?;
    }

    let start = learner.updates_done;
    let bar = if opts.progress {
        indicatif::ProgressBar::new(cfg.updates as u64)
    } else {
        indicatif::ProgressBar::hidden()
    };
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{bar:30} update {pos}/{len} {msg} elapsed {elapsed} ETA {eta}",
        )
        .expect("valid template"),
    );
    bar.set_position(start as u64);
    bar.reset_eta();
    let mut last = None;
    let mut header: Option<Vec<String>> = None;
    for u in start + 1..=cfg.updates {
        let t0 = Instant::now();
        let stats = learner.update(&mut venv);
        let secs = t0.elapsed().as_secs_f64();
        texts.train.push_str(&train_row(&stats, &prov));
        let batch = cfg.rollout_steps as f64 * cfg.num_envs as f64;
        texts.timing.push_str(&format!(
            "{},{},{},{},{},{},{prov}\n",
            u,
            stats.env_steps,
            f6(stats.rollout_s),
            f6(stats.learn_s),
            f6(secs),
            f6(batch / secs.max(1e-9))
        ));
        let is_checkpoint = cfg.checkpoints.contains(&u);
        // A signal asks for a resume point here: the state after update u.
        let stop = crate::base::stop::requested().filter(|_| u < cfg.updates);
        if is_checkpoint {
            let policy = learner.mean_policy();
            let cols = evaluator(&policy, u);
            let names: Vec<String> = cols.iter().map(|(n, _)| n.clone()).collect();
            if texts.checkpoints.is_empty() {
                texts.checkpoints = format!(
                    "checkpoint,env_steps{}\n",
                    names.iter().map(|n| format!(",{n}")).collect::<String>()
                );
            }
            let stored = header.get_or_insert_with(|| {
                texts
                    .checkpoints
                    .lines()
                    .next()
                    .unwrap_or("")
                    .split(',')
                    .skip(2)
                    .map(str::to_string)
                    .collect()
            });
            if *stored != names {
                return Err(Error::CheckFailed(format!(
                    "evaluator columns {names:?} differ from checkpoints.csv's {stored:?}"
                )));
            }
            texts.checkpoints.push_str(&format!(
                "{},{}{}\n",
                u,
                stats.env_steps,
                cols.iter()
                    .map(|(_, v)| format!(",{v}"))
                    .collect::<String>()
            ));
            policy.save(&checkpoint_path(dir, u, "policy"))?;
        }
        if is_checkpoint || stop.is_some() {
            save_state(
                &checkpoint_path(dir, u, "state"),
                u,
                &learner,
                &venv,
                &texts,
            )?;
        }
        if is_checkpoint {
            write_atomic(&dir.join("checkpoints.csv"), texts.checkpoints.as_bytes())?;
            remove_resume_points(dir, |k| cfg.checkpoints.contains(&k), u);
        }
        write_atomic(&dir.join("train.csv"), texts.train.as_bytes())?;
        write_atomic(&dir.join("timing.csv"), texts.timing.as_bytes())?;
        bar.set_position(u as u64);
        bar.set_message(format!(
            "env steps {} return {:.2} kl {:.4}",
            stats.env_steps, stats.mean_return, stats.kl
        ));
        last = Some(stats);
        if let Some(sig) = stop {
            bar.abandon();
            return Err(crate::base::stop::stopped(sig, "update", u as u64, dir));
        }
        if opts.stop_after_update == Some(u) && u < cfg.updates {
            bar.abandon();
            return Ok(TrainSummary {
                resumed_from,
                updates_run: u - start,
                last,
                complete: false,
            });
        }
    }
    remove_resume_points(dir, |k| cfg.checkpoints.contains(&k), cfg.updates);
    mark_complete(dir, &format!("{} updates", cfg.updates), &id)?;
    bar.finish();
    Ok(TrainSummary {
        resumed_from,
        updates_run: cfg.updates - start,
        last,
        complete: true,
    })
}
