//! The SAC training driver: the run-directory conventions of [`crate::learn::train`] for SAC.
//!
//! Files written under `out_dir` (every write atomic):
//!
//! * `train.csv` — one row per `log_interval` timesteps (and at the last timestep):
//!   `timestep, env_steps, mean_return, episodes, critic_loss, actor_loss, entropy_loss,
//!   alpha, q_mean, learning_rate, std`. Losses and `q_mean` are means over the interval's
//!   gradient steps (`nan` if none ran); `alpha`, `learning_rate` (the rate of the next
//!   gradient step) and `std` are the values at the row's timestep; `mean_return` is the mean
//!   undiscounted return of the training episodes that ended in the interval (the previous
//!   value when none did, `nan` before the first); then `spec_hash, crate_version`
//!   ([`TrainOptions::spec_hash`]).
//! * `checkpoints.csv` — `checkpoint, env_steps`, then the evaluator's columns; `checkpoint`
//!   is the timestep k (vector env steps, skrl's `agent_<k>.pt` numbering).
//! * `ckpt-<k>.policy` — the mean-action [`crate::learn::policy::MeanPolicy`] (no scaler; `tanh` with
//!   `tanh_squash`).
//! * `ckpt-<k>.state` — everything to resume byte-identically: the learner (all five
//!   networks, log-std, the five Adam states, log α, counters, episode returns), the replay
//!   buffer, the batch env's states and episode counters, the partial `train.csv` interval,
//!   and the CSV texts. The replay is stored **compactly**: its position, its actions (16 of
//!   the 181 bytes of a transition at the paper's dims) and the batch env's states at the
//!   timestep of its oldest row; loading steps the env from there with the stored actions,
//!   which re-derives every other column bit for bit, and checks that it ends at the stored
//!   env states' digest. A full 1e6 buffer is then ≈ 16 MB of actions plus one env snapshot
//!   (24.1 MB in all at 4096 envs, against ≈ 189 MB stored whole) and takes under a second to
//!   re-derive. The training loop keeps an env snapshot every [`SNAPSHOT_EVERY`] timesteps
//!   and `buffer_rows` before each checkpoint; a stop on a signal goes on up to
//!   [`SNAPSHOT_EVERY`] − 1 timesteps to a timestep it can store compactly. States whose
//!   replay section holds every column (the whole-buffer form) are read too. Only the newest
//!   `keep_states` state files are kept (0 = all).
//! * `timing.csv` — per `train.csv` row: wall-clock seconds, env steps/s and gradient
//!   steps/s, then `spec_hash, crate_version` (the only file that differs between identical
//!   runs).
//! * `done` — written last ([`is_complete`]).
//!
//! All randomness is addressed by timestep or gradient-step index ([`crate::learn::sac::learner`]),
//! so same env + config + seed ⇒ the same bytes in every file but `timing.csv`, for any
//! thread count and for a run killed and resumed from any checkpoint. `--resume` behaves as
//! [`crate::learn::ppo::train::train_ppo`]'s: continue from the newest state, a no-op on a complete run,
//! and a directory holding a run is refused without it. [`TrainOptions::stop_after_update`]
//! counts timesteps here.

use crate::base::codec::{get_value, put_value, Reader, Writer};
use crate::base::error::{Error, Result};
use crate::base::hash::fnv1a64;
use crate::base::io::{e9, f6, write_atomic, PROVENANCE_HEADER};
use crate::env::batch::VecEnv;
use crate::env::Env;
use crate::learn::runfolder::{checkpoint_path, checkpoints_in, Evaluator, TrainOptions};
use crate::learn::sac::learner::step_into_replay;
use crate::learn::sac::{ReplayBuffer, SacConfig, SacLearner, TimestepStats};
use std::collections::VecDeque;
use std::path::Path;
use std::time::Instant;

/// Magic of a SAC `ckpt-<k>.state`.
pub const STATE_MAGIC: &[u8; 8] = b"DBSACST1";

/// Timesteps between the batch env snapshots that compact states start their replay from.
pub const SNAPSHOT_EVERY: u64 = 32;

/// The batch env's states and episode counters after `t` timesteps.
struct Snapshot<S> {
    t: u64,
    states: Vec<S>,
    episodes: Vec<u64>,
}

/// Header of `train.csv` before its provenance columns ([`crate::base::io::PROVENANCE_HEADER`]).
pub const TRAIN_HEADER: &str = "timestep,env_steps,mean_return,episodes,critic_loss,actor_loss,entropy_loss,alpha,q_mean,learning_rate,std";
/// Header of `timing.csv` before its provenance columns.
pub const TIMING_HEADER: &str = "timestep,env_steps,interval_s,env_steps_per_s,grad_steps_per_s";

/// What a call to [`train_sac`] did.
#[derive(Clone, Debug, PartialEq)]
pub struct SacTrainSummary {
    /// The checkpoint (timestep) resumed from, if any.
    pub resumed_from: Option<u64>,
    /// Timesteps run by this call.
    pub timesteps_run: u64,
    /// The last `train.csv` row written by this call (without the newline).
    pub last_row: Option<String>,
    /// The run is complete (`done` written, or already there).
    pub complete: bool,
}

/// Sums over the current `train.csv` interval.
#[derive(Clone, Debug, Default, PartialEq)]
struct Interval {
    episodes: u64,
    return_sum: f64,
    grads: u64,
    critic: f64,
    actor: f64,
    entropy: f64,
    q: f64,
    last_mean_return: f64,
}

impl Interval {
    fn add(&mut self, s: &TimestepStats) {
        self.episodes += s.episodes;
        self.return_sum += s.return_sum;
        for g in &s.grads {
            self.grads += 1;
            self.critic += g.critic_loss;
            self.actor += g.actor_loss;
            self.entropy += g.entropy_loss;
            self.q += g.q_mean;
        }
    }
    fn row(&mut self, t: u64, num_envs: u64, l: &SacLearner, prov: &str) -> String {
        if self.episodes > 0 {
            self.last_mean_return = self.return_sum / self.episodes as f64;
        }
        let g = self.grads as f64;
        let m = |x: f64| {
            if self.grads > 0 {
                e9(x / g)
            } else {
                "nan".into()
            }
        };
        let row = format!(
            "{},{},{},{},{},{},{},{},{},{},{},{prov}\n",
            t,
            t * num_envs,
            f6(self.last_mean_return),
            self.episodes,
            m(self.critic),
            m(self.actor),
            m(self.entropy),
            e9(l.alpha as f64),
            m(self.q),
            e9(l.lr()),
            f6(l.mean_std())
        );
        *self = Interval {
            last_mean_return: self.last_mean_return,
            ..Interval::default()
        };
        row
    }
    fn put(&self, w: &mut Writer) {
        w.u64s(&[self.episodes, self.grads]);
        w.f64s(&[
            self.return_sum,
            self.critic,
            self.actor,
            self.entropy,
            self.q,
            self.last_mean_return,
        ]);
    }
    fn get(r: &mut Reader) -> Result<Self> {
        let (u, f) = (r.u64s()?, r.f64s()?);
        if u.len() != 2 || f.len() != 6 {
            return Err(r.err("bad interval section"));
        }
        Ok(Interval {
            episodes: u[0],
            grads: u[1],
            return_sum: f[0],
            critic: f[1],
            actor: f[2],
            entropy: f[3],
            q: f[4],
            last_mean_return: f[5],
        })
    }
}

struct Texts {
    train: String,
    checkpoints: String,
    timing: String,
}

struct Run<'a, 'e, E: Env> {
    learner: SacLearner,
    replay: ReplayBuffer,
    venv: VecEnv<'e, E>,
    interval: Interval,
    texts: Texts,
    dir: &'a Path,
    /// Env snapshots, oldest first: the newest at or before the replay's oldest row, and all
    /// after it.
    snaps: VecDeque<Snapshot<E::State>>,
}

impl<E: Env> Run<'_, '_, E> {
    /// Records the env after `t` timesteps if `force`, every [`SNAPSHOT_EVERY`] timesteps and
    /// `buffer_rows` before a checkpoint, and drops the snapshots no compact state can need.
    fn note_snapshot(&mut self, t: u64, force: bool) {
        let cfg = &self.learner.cfg;
        let rows = cfg.buffer_rows() as u64;
        let due =
            force || t.is_multiple_of(SNAPSHOT_EVERY) || cfg.checkpoints.contains(&(t + rows));
        if due && self.snaps.back().map(|s| s.t) != Some(t) {
            self.snaps.push_back(Snapshot {
                t,
                states: self.venv.states().to_vec(),
                episodes: self.venv.episodes().to_vec(),
            });
        }
        while self.snaps.len() >= 2 && self.snaps[1].t + rows <= t {
            self.snaps.pop_front();
        }
    }

    /// The snapshot a compact state at timestep `k` starts from: the env before the replay's
    /// oldest row.
    fn snapshot_for(&self, k: u64) -> Option<&Snapshot<E::State>> {
        let s = k.checked_sub(self.replay.filled_rows() as u64)?;
        self.snaps.iter().find(|x| x.t == s)
    }

    /// FNV-1a 64 of the batch env's encoded states and episode counters.
    fn env_digest(&self) -> Result<u64> {
        let mut w = Writer::default();
        for s in self.venv.states() {
            put_value(&mut w, s)?;
        }
        w.u64s(self.venv.episodes());
        Ok(fnv1a64(&w.buf))
    }

    fn save_state(&self, k: u64) -> Result<()> {
        let mut w = Writer::default();
        w.magic(STATE_MAGIC);
        w.u64(k);
        self.learner.put(&mut w);
        let put_envs = |w: &mut Writer, states: &[E::State], episodes: &[u64]| -> Result<()> {
            w.u64(states.len() as u64);
            for s in states {
                put_value(w, s)?;
            }
            w.u64s(episodes);
            Ok(())
        };
        match self.snapshot_for(k) {
            Some(snap) => {
                self.replay.put_compact(&mut w);
                w.u64(snap.t);
                put_envs(&mut w, &snap.states, &snap.episodes)?;
                w.u64(self.env_digest()?);
            }
            None => {
                self.replay.put(&mut w);
                put_envs(&mut w, self.venv.states(), self.venv.episodes())?;
            }
        }
        self.interval.put(&mut w);
        w.str(&self.texts.train);
        w.str(&self.texts.checkpoints);
        crate::base::io::write_durable(&checkpoint_path(self.dir, k as u32, "state"), &w.finish())
    }

    fn load_state(&mut self, k: u64) -> Result<()> {
        let path = checkpoint_path(self.dir, k as u32, "state");
        let bytes = std::fs::read(&path).map_err(|source| Error::Read {
            path: path.clone(),
            source,
        })?;
        let mut r = Reader::new(&bytes, &path, STATE_MAGIC)?;
        if r.u64()? != k {
            return Err(r.err("checkpoint index does not match the file name"));
        }
        self.learner.get(&mut r)?;
        if self.learner.timesteps != k {
            return Err(r.err("learner timestep does not match the checkpoint"));
        }
        // A compact replay section is followed by its snapshot's timestep.
        let compact = match self.replay.get_any(&mut r)? {
            Some(c) => Some((c, r.u64()?)),
            None => None,
        };
        let n = r.u64()? as usize;
        if n != self.venv.len() {
            return Err(r.err("env count differs"));
        }
        let mut states = Vec::with_capacity(n);
        for _ in 0..n {
            let s = get_value::<E::State>(&mut r)?;
            if let Err(m) = self.venv.env().check_state(&s) {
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
        self.snaps.clear();
        match compact {
            Some((c, s)) => {
                // Re-derive the replay: step the env from the snapshot with the stored actions.
                let rows = self.learner.cfg.buffer_rows();
                let filled = if c.full { rows } else { c.index };
                if s + filled as u64 != k {
                    return Err(r.err("the compact replay's snapshot is not at its oldest row"));
                }
                self.venv.restore(states.clone(), episodes.clone());
                self.snaps.push_back(Snapshot {
                    t: s,
                    states,
                    episodes,
                });
                // Oldest row first: from the next write position once wrapped, else from 0.
                let first = if c.full { c.index } else { 0 };
                let row = n * self.venv.env().act_dim();
                for j in 0..filled {
                    let slot = (first + j) % rows;
                    let obs = self.venv.obs().to_vec();
                    let a = &c.actions[slot * row..(slot + 1) * row];
                    step_into_replay(&mut self.venv, &obs, a, &mut self.replay);
                    self.note_snapshot(s + j as u64 + 1, false);
                }
                if r.u64()? != self.env_digest()? {
                    return Err(r.err(
                        "the replay re-derived from its stored actions does not end at the \
                         stored env states (digest differs): the file or this build's env differs",
                    ));
                }
            }
            None => self.venv.restore(states, episodes),
        }
        self.interval = Interval::get(&mut r)?;
        let (train, checkpoints) = (r.string()?, r.string()?);
        if train.lines().next() != Some(format!("{TRAIN_HEADER},{PROVENANCE_HEADER}").as_str()) {
            return Err(r.err(
                "its train.csv has other columns than this version writes (an older ductbench \
                 wrote it): start the run again in a new folder",
            ));
        }
        r.end()?;
        // timing.csv is not part of the state: keep what is on disk up to timestep k.
        let old = std::fs::read_to_string(self.dir.join("timing.csv")).unwrap_or_default();
        let mut timing = format!("{TIMING_HEADER},{PROVENANCE_HEADER}\n");
        for line in old.lines().skip(1) {
            if let Some(t) = line.split(',').next().and_then(|u| u.parse::<u64>().ok()) {
                if t <= k {
                    timing.push_str(line);
                    timing.push('\n');
                }
            }
        }
        self.texts = Texts {
            train,
            checkpoints,
            timing,
        };
        Ok(())
    }

    fn checkpoint(&mut self, k: u64, evaluator: &mut Evaluator<'_>) -> Result<()> {
        let policy = self.learner.mean_policy();
        let cols = evaluator(&policy, k as u32);
        let names: Vec<String> = cols.iter().map(|(n, _)| n.clone()).collect();
        if self.texts.checkpoints.is_empty() {
            self.texts.checkpoints = format!(
                "checkpoint,env_steps{}\n",
                names.iter().map(|n| format!(",{n}")).collect::<String>()
            );
        }
        let stored: Vec<&str> = self
            .texts
            .checkpoints
            .lines()
            .next()
            .unwrap_or("")
            .split(',')
            .skip(2)
            .collect();
        if stored != names {
            return Err(Error::CheckFailed(format!(
                "evaluator columns {names:?} differ from checkpoints.csv's {stored:?}"
            )));
        }
        let env_steps = k * self.venv.len() as u64;
        self.texts.checkpoints.push_str(&format!(
            "{k},{env_steps}{}\n",
            cols.iter()
                .map(|(_, v)| format!(",{v}"))
                .collect::<String>()
        ));
        policy.save(&checkpoint_path(self.dir, k as u32, "policy"))?;
        self.save_state(k)?;
        write_atomic(
            &self.dir.join("checkpoints.csv"),
            self.texts.checkpoints.as_bytes(),
        )?;
        let keep = self.learner.cfg.keep_states as usize;
        if keep > 0 {
            let ks = checkpoints_in(self.dir);
            for &old in ks.iter().take(ks.len().saturating_sub(keep)) {
                let _ = std::fs::remove_file(checkpoint_path(self.dir, old, "state"));
            }
        }
        Ok(())
    }
}

/// Trains SAC on `env` with `cfg` under master seed `seed`, writing the run directory in the
/// module docs and calling `evaluator` at each of `cfg.checkpoints` (timesteps, passed as the
/// evaluator's `u32`). `cfg` must be valid ([`SacConfig::validate`]).
pub fn train_sac<E: Env>(
    env: &E,
    cfg: &SacConfig,
    seed: u64,
    opts: &TrainOptions,
    evaluator: &mut Evaluator<'_>,
) -> Result<SacTrainSummary> {
    let dir = opts.out_dir.as_path();
    let id = crate::learn::runfolder::RunId::new(&opts.spec_hash, seed, "sac");
    let (existing, _lock) = crate::learn::runfolder::prepare_run_dir(opts, &id)?;
    let Some(existing) = existing else {
        return Ok(SacTrainSummary {
            resumed_from: None,
            timesteps_run: 0,
            last_row: None,
            complete: true,
        });
    };
    let n = cfg.num_envs as usize;
    let prov = crate::base::io::provenance(&opts.spec_hash);
    let mut learner = SacLearner::new(cfg, env.obs_dim(), env.act_dim(), seed);
    learner.set_threads(opts.threads);
    let mut run = Run {
        learner,
        replay: ReplayBuffer::new(cfg.buffer_rows(), n, env.obs_dim(), env.act_dim()),
        venv: VecEnv::new(env, n, seed, opts.threads),
        interval: Interval {
            last_mean_return: f64::NAN,
            ..Interval::default()
        },
        texts: Texts {
            train: format!("{TRAIN_HEADER},{PROVENANCE_HEADER}\n"),
            checkpoints: String::new(),
            timing: format!("{TIMING_HEADER},{PROVENANCE_HEADER}\n"),
        },
        dir,
        snaps: VecDeque::new(),
    };
    let mut resumed_from = None;
    if let Some(k) = crate::learn::runfolder::newest_intact_state(dir, &existing, STATE_MAGIC) {
        run.load_state(k as u64)?;
        resumed_from = Some(k as u64);
        write_atomic(&dir.join("train.csv"), run.texts.train.as_bytes())?;
        write_atomic(
            &dir.join("checkpoints.csv"),
            run.texts.checkpoints.as_bytes(),
        )?;
        write_atomic(&dir.join("timing.csv"), run.texts.timing.as_bytes())?;
    }

    let start = run.learner.timesteps;
    run.note_snapshot(start, true);
    let bar = if opts.progress {
        indicatif::ProgressBar::new(cfg.timesteps)
    } else {
        indicatif::ProgressBar::hidden()
    };
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{bar:30} timestep {pos}/{len} {msg} elapsed {elapsed} ETA {eta}",
        )
        .expect("valid template"),
    );
    bar.set_position(start);
    bar.reset_eta();
    let mut last_row = None;
    let mut t_int = Instant::now();
    let (mut int_steps, mut int_grads) = (0u64, 0u64);
    let mut stop_seen: Option<u64> = None;
    for t in start + 1..=cfg.timesteps {
        let s = run.learner.timestep(&mut run.venv, &mut run.replay);
        run.note_snapshot(t, false);
        run.interval.add(&s);
        int_steps += 1;
        int_grads += s.grads.len() as u64;
        if t % cfg.log_interval == 0 || t == cfg.timesteps {
            let row = run.interval.row(t, n as u64, &run.learner, &prov);
            run.texts.train.push_str(&row);
            let secs = t_int.elapsed().as_secs_f64().max(1e-9);
            run.texts.timing.push_str(&format!(
                "{},{},{},{},{},{prov}\n",
                t,
                t * n as u64,
                f6(secs),
                f6((int_steps * n as u64) as f64 / secs),
                f6(int_grads as f64 / secs)
            ));
            t_int = Instant::now();
            (int_steps, int_grads) = (0, 0);
            write_atomic(&dir.join("train.csv"), run.texts.train.as_bytes())?;
            write_atomic(&dir.join("timing.csv"), run.texts.timing.as_bytes())?;
            bar.set_message(format!(
                "return {:.2} alpha {:.4}",
                run.interval.last_mean_return, run.learner.alpha
            ));
            last_row = Some(row.trim_end().to_string());
        }
        if cfg.checkpoints.contains(&t) {
            run.checkpoint(t, evaluator)?;
            crate::learn::runfolder::remove_resume_points(
                dir,
                |k| cfg.checkpoints.contains(&(k as u64)),
                t as u32,
            );
        }
        bar.set_position(t);
        if let (Some(sig), true) = (crate::base::stop::requested(), t < cfg.timesteps) {
            // A resume point: the state after timestep t (a checkpoint's is already saved),
            // at the first timestep it can be stored compactly, or SNAPSHOT_EVERY later.
            let asked = *stop_seen.get_or_insert(t);
            let is_ckpt = cfg.checkpoints.contains(&t);
            if is_ckpt || run.snapshot_for(t).is_some() || t - asked >= SNAPSHOT_EVERY {
                if !is_ckpt {
                    run.save_state(t)?;
                }
                bar.abandon();
                return Err(crate::base::stop::stopped(sig, "timestep", t, dir));
            }
        }
        if opts.stop_after_update.map(u64::from) == Some(t) && t < cfg.timesteps {
            bar.abandon();
            return Ok(SacTrainSummary {
                resumed_from,
                timesteps_run: t - start,
                last_row,
                complete: false,
            });
        }
    }
    crate::learn::runfolder::remove_resume_points(
        dir,
        |k| cfg.checkpoints.contains(&(k as u64)),
        cfg.timesteps as u32,
    );
    crate::learn::runfolder::mark_complete(dir, &format!("{} timesteps", cfg.timesteps), &id)?;
    bar.finish();
    Ok(SacTrainSummary {
        resumed_from,
        timesteps_run: cfg.timesteps - start,
        last_row,
        complete: true,
    })
}
