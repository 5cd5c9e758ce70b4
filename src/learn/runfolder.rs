//! A run folder: its identity (what is being written into it), its lock (one writer at a time),
//! its checkpoints and completion marker, and the options both learners' drivers take.
//!
//! - `run.id` — written when a run starts in an empty folder: the spec's content hash, the
//!   master seed, the learner and the crate version, one `key = value` line each. Resuming,
//!   re-running and `reproduce`'s skip compare it with what they are about to write; a
//!   different identity is refused (exit 2, both identities named), so one folder never holds
//!   the results of two specs, seeds or versions. `done` repeats it.
//! - `.lock` — an OS advisory lock (`File::try_lock`, exclusive, non-blocking) held for the writer's
//!   life and released by the OS when the process ends, however it ends: a second writer is
//!   refused with the holder's pid; a stale lock of a dead process cannot block.
//! - A folder that holds files but no run (no `run.id`, `done` or checkpoint state) is refused
//!   unless the caller forces it: a run never overwrites a folder it did not make.

use crate::base::codec::Reader;
use crate::base::error::{Error, Result};
use crate::base::io::{write_atomic, write_durable, CRATE_VERSION};
use crate::learn::policy::MeanPolicy;
use std::fs::File;
use std::path::{Path, PathBuf};

/// The identity file of a run folder.
pub const ID_FILE: &str = "run.id";
/// The lock file of a run folder.
pub const LOCK_FILE: &str = ".lock";

/// What a run folder holds: spec hash, master seed, learner, crate version.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RunId {
    /// The spec's content hash (`none` for runs without a spec).
    pub spec_hash: String,
    /// The master seed.
    pub seed: u64,
    /// The learner: `ppo`, `sac` or `scripted`.
    pub algo: String,
    /// The crate version that writes it.
    pub crate_version: String,
}

impl RunId {
    /// The identity of a run this version writes.
    pub fn new(spec_hash: &str, seed: u64, algo: &str) -> RunId {
        RunId {
            spec_hash: spec_hash.into(),
            seed,
            algo: algo.into(),
            crate_version: CRATE_VERSION.into(),
        }
    }

    /// The `run.id` text.
    pub fn to_text(&self) -> String {
        format!(
            "spec_hash = {}\nseed = {}\nalgo = {}\ncrate_version = {}\n",
            self.spec_hash, self.seed, self.algo, self.crate_version
        )
    }

    /// One line for messages.
    pub fn describe(&self) -> String {
        format!(
            "spec hash {}, seed {}, {}, ductbench {}",
            self.spec_hash, self.seed, self.algo, self.crate_version
        )
    }

    /// Parses [`to_text`](Self::to_text)'s format (lines in any order; all four keys needed).
    pub fn parse(text: &str) -> Option<RunId> {
        let get = |key: &str| {
            text.lines().find_map(|l| {
                let (k, v) = l.split_once('=')?;
                (k.trim() == key).then(|| v.trim().to_string())
            })
        };
        Some(RunId {
            spec_hash: get("spec_hash")?,
            seed: get("seed")?.parse().ok()?,
            algo: get("algo")?,
            crate_version: get("crate_version")?,
        })
    }

    /// The identity recorded in `dir`, if any (`Err` when `run.id` exists but is unreadable).
    pub fn read(dir: &Path) -> Result<Option<RunId>> {
        let path = dir.join(ID_FILE);
        if !path.is_file() {
            return Ok(None);
        }
        let text = crate::base::io::read_to_string(&path)?;
        RunId::parse(&text).map(Some).ok_or_else(|| Error::Parse {
            path,
            message: "not a run identity (expected spec_hash, seed, algo, crate_version)".into(),
        })
    }

    /// `Ok` when `dir` records this identity or none; otherwise the refusal naming both.
    pub fn check(&self, dir: &Path) -> Result<()> {
        match RunId::read(dir)? {
            Some(found) if found != *self => Err(self.mismatch(dir, &found)),
            _ => Ok(()),
        }
    }

    fn mismatch(&self, dir: &Path, found: &RunId) -> Error {
        Error::Invalid {
            path: dir.join(ID_FILE),
            field: "run identity".into(),
            value: found.describe(),
            allowed: format!(
                "this command writes {}: refusing to mix two runs in one folder (use another \
                 folder)",
                self.describe()
            ),
        }
    }
}

/// `true` when `dir` holds a run: its identity, its `done` marker or a checkpoint state.
pub fn holds_run(dir: &Path) -> bool {
    dir.join(ID_FILE).is_file()
        || dir.join("done").is_file()
        || std::fs::read_dir(dir).is_ok_and(|rd| {
            rd.flatten()
                .any(|e| e.file_name().to_string_lossy().ends_with(".state"))
        })
}

/// `true` when `dir` exists and holds anything but its lock file.
pub fn holds_files(dir: &Path) -> bool {
    std::fs::read_dir(dir).is_ok_and(|rd| rd.flatten().any(|e| e.file_name() != LOCK_FILE))
}

/// Checks that `dir` may receive the run `id`: empty or missing, or holding that same run
/// (`run.id` equal), or holding other files with `force`. A run folder without `run.id` (an
/// older ductbench's) is refused too: its identity cannot be checked.
///
/// First removes the temporary files of a writer killed mid-write
/// ([`crate::base::io::remove_dead_temps`]).
pub fn admit(dir: &Path, id: &RunId, force: bool) -> Result<()> {
    crate::base::io::remove_dead_temps(dir);
    if holds_run(dir) {
        return match RunId::read(dir)? {
            Some(found) if found == *id => Ok(()),
            Some(found) => Err(id.mismatch(dir, &found)),
            None => Err(Error::Invalid {
                path: dir.to_path_buf(),
                field: "run identity".into(),
                value: format!("no {ID_FILE}"),
                allowed: "this folder holds a run whose spec, seed and version were not \
                          recorded (an older ductbench wrote it): start again in a new folder"
                    .into(),
            }),
        };
    }
    if holds_files(dir) && !force {
        return Err(Error::Invalid {
            path: dir.to_path_buf(),
            field: "--out".into(),
            value: "a folder with other files and no run".into(),
            allowed: "an empty or new folder, or one holding this run (pass --force to write \
                      into it anyway)"
                .into(),
        });
    }
    Ok(())
}

/// Records `id` in `dir` (when it is not there yet).
pub fn record(dir: &Path, id: &RunId) -> Result<()> {
    if RunId::read(dir)?.is_none() {
        write_durable(&dir.join(ID_FILE), id.to_text().as_bytes())?;
    }
    Ok(())
}

/// The exclusive lock of a run folder, held until dropped (or the process ends).
#[derive(Debug)]
pub struct RunLock {
    _file: File,
    /// The lock file.
    pub path: PathBuf,
}

/// Creates `dir` if needed and takes its lock; a folder locked by another live process is
/// refused (exit 2) with that process's pid.
pub fn lock(dir: &Path) -> Result<RunLock> {
    let path = dir.join(LOCK_FILE);
    let werr = |source| Error::Write {
        path: path.clone(),
        source,
    };
    std::fs::create_dir_all(dir).map_err(werr)?;
    let file = std::fs::OpenOptions::new()
        .read(true)
        .write(true)
        .create(true)
        .truncate(false)
        .open(&path)
        .map_err(werr)?;
    if !try_lock(&file) {
        let holder = std::fs::read_to_string(&path).unwrap_or_default();
        return Err(Error::Usage(format!(
            "{}: run folder in use by pid {} (another ductbench writes into it); wait for it \
             or choose another folder",
            dir.display(),
            holder.trim()
        )));
    }
    // The holder's pid, for the message above (the lock itself is the flock, not this text).
    file.set_len(0).map_err(werr)?;
    std::io::Write::write_all(&mut &file, format!("{}\n", std::process::id()).as_bytes())
        .map_err(werr)?;
    Ok(RunLock { _file: file, path })
}

/// An exclusive, non-blocking OS lock (`File::try_lock`: `flock` on Unix, `LockFileEx` on
/// Windows), released by the OS when the process ends however it ends. An OS without file
/// locks reports it as an error, and the folder is then taken as unlocked.
fn try_lock(file: &File) -> bool {
    match file.try_lock() {
        Ok(()) => true,
        Err(std::fs::TryLockError::WouldBlock) => false,
        Err(std::fs::TryLockError::Error(_)) => true,
    }
}

/// How to run.
#[derive(Clone, Debug)]
pub struct TrainOptions {
    /// The run directory (created if missing).
    pub out_dir: PathBuf,
    /// Threads for the batch env and the network passes (results do not depend on it); ≥ 1.
    pub threads: usize,
    /// Continue from the last complete checkpoint in `out_dir` (a fresh start if none; a
    /// no-op if the run is complete). Without it, a directory holding a run is refused.
    pub resume: bool,
    /// Show the progress bar on stderr.
    pub progress: bool,
    /// Test hook: return after this unit of training — update (PPO) or timestep (SAC) — as a
    /// killed process would (no `done` marker, rows after the last checkpoint already
    /// written); a no-op at or past the run's last unit.
    pub stop_after_update: Option<u32>,
    /// The spec's content hash, written into the `spec_hash` column of `train.csv` and
    /// `timing.csv` beside the crate version; `none` by default (runs without a spec).
    pub spec_hash: String,
    /// The effective spec as TOML, written to `spec.toml` when the run starts (none by
    /// default).
    pub spec_toml: Option<String>,
    /// Write into a folder that holds other files and no run (default false: refused).
    pub force: bool,
}

impl TrainOptions {
    /// Defaults: 1 thread, no resume, no progress bar, no stop, spec hash `none`.
    pub fn new(out_dir: impl Into<PathBuf>) -> Self {
        TrainOptions {
            out_dir: out_dir.into(),
            threads: 1,
            resume: false,
            progress: false,
            stop_after_update: None,
            spec_hash: "none".into(),
            spec_toml: None,
            force: false,
        }
    }
}

/// The evaluator hook: called at each checkpoint with the mean-action policy and the update
/// index; returns `(column, value)` pairs appended to `checkpoints.csv` after
/// `checkpoint,env_steps`. Values must be formatted deterministically (e.g. [`f6`]); the
/// columns must be the same at every checkpoint.
pub type Evaluator<'a> = dyn FnMut(&MeanPolicy, u32) -> Vec<(String, String)> + 'a;

/// Writes the `done` marker (last file of a run): a one-line summary, then the run's identity.
pub fn mark_complete(dir: &Path, what: &str, id: &RunId) -> Result<()> {
    crate::base::io::write_durable(
        &dir.join("done"),
        format!("complete: {what}\n{}", id.to_text()).as_bytes(),
    )
}

/// `true` when `dir` holds a complete run (its `done` marker exists).
pub fn is_complete(dir: &Path) -> bool {
    dir.join("done").is_file()
}

/// Prepares `opts.out_dir` for the run `id` and locks it ([`crate::learn::runfolder`]): refused
/// (exit 2) when it holds another run, files but no run (unless `force`), or is locked by
/// another process. Then `None` when it holds this run complete and `resume` is set (nothing
/// to do); an error when it holds this run and `resume` is not set; otherwise its checkpoint
/// indices (empty for a fresh start, which records `run.id` and `spec.toml`). The lock is held
/// while the returned guard lives. Shared by PPO and SAC.
pub fn prepare_run_dir(opts: &TrainOptions, id: &RunId) -> Result<(Option<Vec<u32>>, RunLock)> {
    let dir = &opts.out_dir;
    admit(dir, id, opts.force)?;
    let lock = lock(dir)?;
    // Checked again under the lock: another writer may have started in between.
    admit(dir, id, opts.force)?;
    if is_complete(dir) && opts.resume {
        return Ok((None, lock));
    }
    let existing = checkpoints_in(dir);
    if !opts.resume && (is_complete(dir) || !existing.is_empty()) {
        return Err(Error::Usage(format!(
            "{} already holds a run; pass --resume to continue it or choose an empty directory",
            dir.display()
        )));
    }
    record(dir, id)?;
    if let Some(text) = &opts.spec_toml {
        write_atomic(&dir.join("spec.toml"), text.as_bytes())?;
    }
    Ok((Some(existing), lock))
}

/// The newest of `existing` (ascending checkpoint indices) whose `ckpt-<k>.state` is intact
/// (length, FNV checksum and `magic` verified), saying on stderr which newer ones it skipped
/// and why (a damaged file: a disk fault, a copy cut short). A state that is intact but refused
/// on reading (another version's columns, other sizes) is not skipped: that refusal stands.
pub fn newest_intact_state(dir: &Path, existing: &[u32], magic: &[u8; 8]) -> Option<u32> {
    for &k in existing.iter().rev() {
        let path = checkpoint_path(dir, k, "state");
        let check = std::fs::read(&path)
            .map_err(|source| Error::Read {
                path: path.clone(),
                source,
            })
            .and_then(|b| Reader::new(&b, &path, magic).map(|_| ()));
        match check {
            Ok(()) => return Some(k),
            Err(e) => eprintln!("warning: skipping checkpoint {k} on resume: {e}"),
        }
    }
    if !existing.is_empty() {
        eprintln!("warning: no intact checkpoint state: the run starts again from the beginning");
    }
    None
}

/// Removes the resume points (states at updates that are not checkpoints, written when a run
/// stopped on a signal) older than `upto`: the run has passed them, and an uninterrupted run
/// has no such files.
pub fn remove_resume_points(dir: &Path, is_checkpoint: impl Fn(u32) -> bool, upto: u32) {
    for k in checkpoints_in(dir) {
        if k < upto && !is_checkpoint(k) {
            let _ = std::fs::remove_file(checkpoint_path(dir, k, "state"));
        }
    }
}

/// `ckpt-<k>.<ext>` in `dir`.
pub fn checkpoint_path(dir: &Path, k: u32, ext: &str) -> PathBuf {
    dir.join(format!("ckpt-{k}.{ext}"))
}

/// The checkpoint indices with a `ckpt-<k>.state` file in `dir`, ascending.
pub fn checkpoints_in(dir: &Path) -> Vec<u32> {
    let mut ks: Vec<u32> = std::fs::read_dir(dir)
        .into_iter()
        .flatten()
        .flatten()
        .filter_map(|e| {
            let name = e.file_name().into_string().ok()?;
            name.strip_prefix("ckpt-")?
                .strip_suffix(".state")?
                .parse()
                .ok()
        })
        .collect();
    ks.sort_unstable();
    ks
}
