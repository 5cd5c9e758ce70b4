//! The run writer both learners train through: it owns the run folder while a run is written
//! (identity and lock from [`crate::learn::runfolder`]), the CSV texts, checkpoints, resume,
//! the progress bar and the stop on a signal; a `Learner` (crate-internal) says what differs
//! between PPO and SAC (a unit of training, the state file's body, the CSV rows).
//!
//! Files written under `out_dir` (every write atomic, [`crate::base::io::write_atomic`]; state
//! files durable):
//!
//! * `train.csv` — the learner's header, then `spec_hash, crate_version`
//!   ([`crate::base::io::PROVENANCE_HEADER`]); one row per row the learner makes.
//! * `checkpoints.csv` — one row per checkpoint: `checkpoint, env_steps`, then the evaluator's
//!   columns in the order it returns them (the same at every checkpoint, else the run stops
//!   with an error). `checkpoint` is the unit index k.
//! * `ckpt-<k>.policy` — the deterministic mean-action [`MeanPolicy`] after unit k.
//! * `ckpt-<k>.state` — the learner's magic, its body, then the text of
//!   `train.csv` and `checkpoints.csv` up to unit k: everything to resume byte-identically.
//!   Written at each checkpoint and, as a resume point, where a signal stopped the run.
//! * `timing.csv` — wall-clock times (the only file that differs between identical runs); not
//!   part of the state: on resume its rows after unit k are dropped.
//! * `done` — written last: `complete: <units> <unit>s`, then the run's identity
//!   ([`crate::learn::runfolder::is_complete`]).
//! * `run.id`, `.lock`, `spec.toml` — the folder's identity and lock
//!   ([`crate::learn::runfolder`]), and the effective spec when the run has one
//!   ([`TrainOptions::spec_toml`]).
//!
//! Resume continues from the newest intact state; a state whose `train.csv` has other columns
//! than this version writes is refused. Same env + config + seed ⇒ the same bytes in every
//! file but `timing.csv`, for any thread count, stopped and resumed anywhere.

use crate::base::codec::{get_value, put_value, Reader, Writer};
use crate::base::error::{Error, Result};
use crate::base::io::{write_atomic, write_durable, PROVENANCE_HEADER};
use crate::env::batch::VecEnv;
use crate::env::Env;
use crate::learn::policy::MeanPolicy;
use crate::learn::runfolder::{
    checkpoint_path, checkpoints_in, mark_complete, newest_intact_state, prepare_run_dir,
    remove_resume_points, Evaluator, RunId, TrainOptions,
};
use std::path::Path;

/// The names and magic of one learner's run folder.
pub(crate) struct RunFormat {
    /// The learner in `run.id` (`ppo`, `sac`).
    pub algo: &'static str,
    /// What one unit of training is called in messages and the progress bar (`update`,
    /// `timestep`).
    pub unit: &'static str,
    /// The first 8 bytes of `ckpt-<k>.state`.
    pub magic: &'static [u8; 8],
    /// `train.csv`'s columns before the provenance columns.
    pub train_header: &'static str,
    /// `timing.csv`'s columns before the provenance columns.
    pub timing_header: &'static str,
}

/// What one unit of training gave the writer.
pub(crate) struct Step {
    /// The `train.csv` and `timing.csv` rows this unit ends, each with its newline, if any.
    pub rows: Option<(String, String)>,
    /// Env steps (all envs) after the unit: `checkpoints.csv`'s `env_steps`.
    pub env_steps: u64,
    /// The progress bar's new message, if any.
    pub message: Option<String>,
}

/// What a learner tells the run writer: its units of training, its state file's body, its rows.
pub(crate) trait Learner {
    /// The run folder's names and magic.
    const FORMAT: RunFormat;
    /// The units of the whole run.
    fn units(&self) -> u64;
    /// The units done (after a resume, the checkpoint's k).
    fn units_done(&self) -> u64;
    /// `true` when unit `k` is a checkpoint.
    fn is_checkpoint(&self, k: u64) -> bool;
    /// Takes unit `k` (the next one); `prov` is the provenance cells ending each row.
    fn step(&mut self, k: u64, prov: &str) -> Step;
    /// The mean-action policy now.
    fn mean_policy(&self) -> MeanPolicy;
    /// Writes the state after unit `k`, between the magic and the CSV texts.
    fn put(&self, w: &mut Writer, k: u64) -> Result<()>;
    /// Reads what [`put`](Self::put) wrote for unit `k` and takes that state.
    fn get(&mut self, r: &mut Reader<'_>, k: u64) -> Result<()>;
    /// The newest state files kept at a checkpoint (0: all).
    fn keep_states(&self) -> usize {
        0
    }
    /// `true` when a signal that arrived at unit `asked` may stop the run after unit `k`
    /// (`k ≥ asked`, `k` no checkpoint) with a resume point. Default: at once.
    fn may_stop_at(&self, _k: u64, _asked: u64) -> bool {
        true
    }
}

/// How [`train`] ended.
pub(crate) struct RunEnd<L> {
    /// The learner after its last unit; `None` when the folder held the complete run already.
    pub learner: Option<L>,
    /// The checkpoint resumed from, if any.
    pub resumed_from: Option<u32>,
    /// Units run by this call.
    pub units_run: u64,
    /// The run is complete (`done` written, or already there).
    pub complete: bool,
}

/// `k` as the `u32` that names checkpoint files and is passed to the evaluator; past
/// `u32::MAX`, an error (exit 2).
pub(crate) fn index(k: u64) -> Result<u32> {
    u32::try_from(k).map_err(|_| {
        Error::Usage(format!(
            "unit {k} is past {}, the largest checkpoint number of a run folder",
            u32::MAX
        ))
    })
}

/// Writes a batch env's states and episode counters (a state file's env section).
pub(crate) fn put_envs<S: serde::Serialize>(
    w: &mut Writer,
    states: &[S],
    episodes: &[u64],
) -> Result<()> {
    w.u64(states.len() as u64);
    for s in states {
        put_value(w, s)?;
    }
    w.u64s(episodes);
    Ok(())
}

/// Reads what [`put_envs`] wrote for `venv`: as many states as it has envs, each accepted by
/// its env's `check_state`, and episode counters below the seed streams' limit.
pub(crate) fn get_envs<E: Env>(
    r: &mut Reader<'_>,
    venv: &VecEnv<'_, E>,
) -> Result<(Vec<E::State>, Vec<u64>)> {
    let n = r.u64()? as usize;
    if n != venv.len() {
        return Err(r.err("env count differs"));
    }
    let mut states = Vec::with_capacity(n);
    for _ in 0..n {
        let s = get_value::<E::State>(r)?;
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
    Ok((states, episodes))
}

/// Trains the learner `new` makes under master seed `seed` into `opts.out_dir`, writing the
/// files in the module docs and calling `evaluator` at each checkpoint. The learner is made
/// only when there is something to do; the folder stays locked until the call returns.
pub(crate) fn train<L: Learner>(
    opts: &TrainOptions,
    seed: u64,
    new: impl FnOnce() -> L,
    evaluator: &mut Evaluator<'_>,
) -> Result<RunEnd<L>> {
    let f = &L::FORMAT;
    let id = RunId::new(&opts.spec_hash, seed, f.algo);
    let (existing, _lock) = prepare_run_dir(opts, &id)?;
    let Some(existing) = existing else {
        return Ok(RunEnd {
            learner: None,
            resumed_from: None,
            units_run: 0,
            complete: true,
        });
    };
    let mut learner = new();
    let mut w = RunWriter {
        dir: &opts.out_dir,
        prov: crate::base::io::provenance(&opts.spec_hash),
        texts: Texts::new(f),
    };
    let units = learner.units();
    let last = index(units)?;
    let resumed_from = newest_intact_state(w.dir, &existing, f.magic);
    if let Some(k) = resumed_from {
        w.load_state(&mut learner, k.into())?;
        w.write_csvs(true)?;
    }
    let start = learner.units_done();
    let bar = progress_bar(opts.progress, f.unit, units, start);
    let mut asked = None;
    for k in start + 1..=units {
        let step = learner.step(k, &w.prov);
        if let Some((train, timing)) = &step.rows {
            w.texts.train.push_str(train);
            w.texts.timing.push_str(timing);
            w.write_csvs(false)?;
        }
        if let Some(m) = step.message {
            bar.set_message(m);
        }
        let is_checkpoint = learner.is_checkpoint(k);
        if is_checkpoint {
            w.checkpoint(&learner, k, step.env_steps, evaluator)?;
        }
        bar.set_position(k);
        if let (Some(sig), true) = (crate::base::stop::requested(), k < units) {
            // A resume point: the state after unit k (a checkpoint's is saved already), where
            // the learner can store it.
            let asked = *asked.get_or_insert(k);
            if is_checkpoint || learner.may_stop_at(k, asked) {
                if !is_checkpoint {
                    w.save_state(&learner, k)?;
                }
                bar.abandon();
                return Err(crate::base::stop::stopped(sig, f.unit, k, w.dir));
            }
        }
        if opts.stop_after_update.map(u64::from) == Some(k) && k < units {
            bar.abandon();
            return Ok(RunEnd {
                learner: Some(learner),
                resumed_from,
                units_run: k - start,
                complete: false,
            });
        }
    }
    remove_resume_points(w.dir, |j| learner.is_checkpoint(j.into()), last);
    mark_complete(w.dir, &format!("{units} {}s", f.unit), &id)?;
    bar.finish();
    Ok(RunEnd {
        learner: Some(learner),
        resumed_from,
        units_run: units - start,
        complete: true,
    })
}

/// The progress bar on stderr (hidden unless `show`), at `start` of `units`.
fn progress_bar(show: bool, unit: &str, units: u64, start: u64) -> Bar {
    Bar::new(show, unit, units, start)
}

/// The training progress bar: indicatif's with the `progress` feature (part of the default
/// `cli`), nothing without it (the Python module).
#[cfg(feature = "progress")]
struct Bar(indicatif::ProgressBar);

#[cfg(feature = "progress")]
impl Bar {
    fn new(show: bool, unit: &str, units: u64, start: u64) -> Bar {
        let bar = if show {
            indicatif::ProgressBar::new(units)
        } else {
            indicatif::ProgressBar::hidden()
        };
        bar.set_style(
            indicatif::ProgressStyle::with_template(&format!(
                "{{bar:30}} {unit} {{pos}}/{{len}} {{msg}} elapsed {{elapsed}} ETA {{eta}}"
            ))
            .expect("valid template"),
        );
        bar.set_position(start);
        bar.reset_eta();
        Bar(bar)
    }
    fn set_message(&self, m: String) {
        self.0.set_message(m);
    }
    fn set_position(&self, k: u64) {
        self.0.set_position(k);
    }
    fn abandon(&self) {
        self.0.abandon();
    }
    fn finish(&self) {
        self.0.finish();
    }
}

#[cfg(not(feature = "progress"))]
struct Bar;

#[cfg(not(feature = "progress"))]
impl Bar {
    fn new(_show: bool, _unit: &str, _units: u64, _start: u64) -> Bar {
        Bar
    }
    fn set_message(&self, _m: String) {}
    fn set_position(&self, _k: u64) {}
    fn abandon(&self) {}
    fn finish(&self) {}
}

/// The text of `train.csv`, `checkpoints.csv` and `timing.csv`, kept whole and written whole.
struct Texts {
    train: String,
    checkpoints: String,
    timing: String,
}

impl Texts {
    /// A fresh run's: the two headers, no checkpoints (their header comes with the first).
    fn new(f: &RunFormat) -> Texts {
        Texts {
            train: format!("{},{PROVENANCE_HEADER}\n", f.train_header),
            checkpoints: String::new(),
            timing: format!("{},{PROVENANCE_HEADER}\n", f.timing_header),
        }
    }
}

/// The open run folder: where, the provenance cells, the CSV texts.
struct RunWriter<'a> {
    dir: &'a Path,
    prov: String,
    texts: Texts,
}

impl RunWriter<'_> {
    /// Writes `train.csv` and `timing.csv`, and `checkpoints.csv` too with `all`.
    fn write_csvs(&self, all: bool) -> Result<()> {
        write_atomic(&self.dir.join("train.csv"), self.texts.train.as_bytes())?;
        if all {
            write_atomic(
                &self.dir.join("checkpoints.csv"),
                self.texts.checkpoints.as_bytes(),
            )?;
        }
        write_atomic(&self.dir.join("timing.csv"), self.texts.timing.as_bytes())
    }

    /// Checkpoint `k`: evaluates the mean policy, appends its `checkpoints.csv` row, saves
    /// `ckpt-<k>.policy` and `ckpt-<k>.state`, and removes the states it supersedes.
    fn checkpoint<L: Learner>(
        &mut self,
        l: &L,
        k: u64,
        env_steps: u64,
        evaluator: &mut Evaluator<'_>,
    ) -> Result<()> {
        let ki = index(k)?;
        let policy = l.mean_policy();
        let cols = evaluator(&policy, ki);
        let names: Vec<&str> = cols.iter().map(|(n, _)| n.as_str()).collect();
        if self.texts.checkpoints.is_empty() {
            self.texts.checkpoints = format!(
                "checkpoint,env_steps{}\n",
                names.iter().map(|n| format!(",{n}")).collect::<String>()
            );
        }
        let header = self.texts.checkpoints.lines().next().unwrap_or("");
        let stored: Vec<&str> = header.split(',').skip(2).collect();
        if stored != names {
            return Err(Error::CheckFailed(format!(
                "evaluator columns {names:?} differ from checkpoints.csv's {stored:?}"
            )));
        }
        let values: String = cols.iter().map(|(_, v)| format!(",{v}")).collect();
        self.texts
            .checkpoints
            .push_str(&format!("{k},{env_steps}{values}\n"));
        policy.save(&checkpoint_path(self.dir, ki, "policy"))?;
        self.save_state(l, k)?;
        write_atomic(
            &self.dir.join("checkpoints.csv"),
            self.texts.checkpoints.as_bytes(),
        )?;
        let keep = l.keep_states();
        if keep > 0 {
            let ks = checkpoints_in(self.dir);
            for &old in ks.iter().take(ks.len().saturating_sub(keep)) {
                let _ = std::fs::remove_file(checkpoint_path(self.dir, old, "state"));
            }
        }
        remove_resume_points(self.dir, |j| l.is_checkpoint(j.into()), ki);
        Ok(())
    }

    /// Writes `ckpt-<k>.state`: magic, the learner's body, the `train.csv` and
    /// `checkpoints.csv` texts.
    fn save_state<L: Learner>(&self, l: &L, k: u64) -> Result<()> {
        let mut w = Writer::default();
        w.magic(L::FORMAT.magic);
        l.put(&mut w, k)?;
        w.str(&self.texts.train);
        w.str(&self.texts.checkpoints);
        write_durable(&checkpoint_path(self.dir, index(k)?, "state"), &w.finish())
    }

    /// Reads `ckpt-<k>.state` into `l` and the texts (refusing a `train.csv` with other
    /// columns); `timing.csv` keeps its rows on disk up to unit k.
    fn load_state<L: Learner>(&mut self, l: &mut L, k: u64) -> Result<()> {
        let f = &L::FORMAT;
        let path = checkpoint_path(self.dir, index(k)?, "state");
        let bytes = std::fs::read(&path).map_err(|source| Error::Read {
            path: path.clone(),
            source,
        })?;
        let mut r = Reader::new(&bytes, &path, f.magic)?;
        l.get(&mut r, k)?;
        let (train, checkpoints) = (r.string()?, r.string()?);
        let header = format!("{},{PROVENANCE_HEADER}", f.train_header);
        if train.lines().next() != Some(header.as_str()) {
            return Err(r.err(
                "its train.csv has other columns than this version writes (an older ductbench \
                 wrote it): start the run again in a new folder",
            ));
        }
        r.end()?;
        let old = std::fs::read_to_string(self.dir.join("timing.csv")).unwrap_or_default();
        let mut timing = Texts::new(f).timing;
        for line in old.lines().skip(1) {
            if let Some(u) = line.split(',').next().and_then(|u| u.parse::<u64>().ok()) {
                if u <= k {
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
}
