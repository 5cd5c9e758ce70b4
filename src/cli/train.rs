//! `ductbench train`: train PPO or SAC on a spec, evaluating at its checkpoints.

use crate::base::error::{Error, Result};
use crate::experiment::spec::Spec;
use crate::learn::runfolder::TrainOptions;
use std::path::{Path, PathBuf};

/// Arguments of `ductbench train`.
#[derive(Debug, clap::Args)]
pub struct TrainArgs {
    /// Bench-spec file with `algo = "ppo"` or `"sac"`.
    #[arg(long)]
    pub spec: PathBuf,
    /// Master seed.
    #[arg(long)]
    pub seed: u64,
    /// Run folder: checkpoints.csv, train.csv, timing.csv, ckpt-<k>.policy/.state, run.id,
    /// spec.toml, done. It must be new or empty, or hold this same run (spec hash, seed, learner
    /// and version, checked against its run.id); one writer at a time.
    #[arg(long)]
    pub out: PathBuf,
    /// Override a spec field before validation, `section.field=value` (repeatable; TOML
    /// values, a bare word is a string), e.g. `--set env.episode_steps=1500`. The spec hash
    /// and the run folder's spec.toml are of the result.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// Threads (results are byte-identical for any count).
    #[arg(long, default_value_t = 2)]
    pub threads: usize,
    /// Continue from the last checkpoint in --out (required if --out already holds a run).
    #[arg(long)]
    pub resume: bool,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
    /// Write into an --out that holds other files but no run (they are kept unless a run
    /// file of the same name replaces them).
    #[arg(long)]
    pub force: bool,
    /// Also write TensorBoard event files into DIR (default `<out>/tb`): train.csv's columns
    /// under skrl's tag names and each checkpoint's evaluation metrics as `Eval / <column>`,
    /// at step env_steps, updated as the run goes. They carry wall-clock times (never
    /// goldens); the CSVs are the same with or without them.
    #[arg(long, value_name = "DIR", num_args = 0..=1)]
    pub tensorboard: Option<Option<PathBuf>>,
}

/// Runs `ductbench train`.
pub fn run(a: TrainArgs) -> Result<()> {
    if a.threads == 0 || a.threads > 256 {
        return Err(Error::Usage(format!(
            "--threads {}: allowed 1..=256",
            a.threads
        )));
    }
    let spec = Spec::load_with(&a.spec, &a.set)?;
    let train = || {
        crate::flight::catch_duct_failure(&a.spec, || {
            let opts = TrainOptions {
                threads: a.threads,
                resume: a.resume,
                progress: !a.quiet,
                force: a.force,
                ..TrainOptions::new(&a.out)
            };
            crate::experiment::train::train_spec(&spec, a.seed, opts)
        })
    };
    match &a.tensorboard {
        None => train(),
        Some(dir) => {
            let dir = dir.clone().unwrap_or_else(|| a.out.join("tb"));
            with_tensorboard(&a.out, &dir, train)
        }
    }
}

/// Runs `train` while a thread mirrors the run folder's CSVs into TensorBoard event files in
/// `dir` ([`crate::experiment::tensorboard::Mirror`]) about once a second, then once more at the end. While
/// it runs, the mirror reads only a `train.csv` written since the command started (a folder
/// the run refuses, holding another run, is never mirrored); at the end, only if the run
/// succeeded or stopped at a resume point. The training's result comes first; a failure to
/// write the event files is reported after it.
fn with_tensorboard(out: &Path, dir: &Path, train: impl FnOnce() -> Result<()>) -> Result<()> {
    use std::sync::atomic::{AtomicBool, Ordering};
    let started = std::time::SystemTime::now() - std::time::Duration::from_secs(1);
    let done = AtomicBool::new(false);
    let mirror = std::sync::Mutex::new(crate::experiment::tensorboard::Mirror::new(out, dir));
    let fresh = || {
        std::fs::metadata(out.join("train.csv"))
            .and_then(|m| m.modified())
            .is_ok_and(|t| t >= started)
    };
    let (result, live) = std::thread::scope(|scope| {
        let poll = scope.spawn(|| -> Result<()> {
            while !done.load(Ordering::Relaxed) {
                for _ in 0..10 {
                    if done.load(Ordering::Relaxed) {
                        // The run's result decides whether the end is mirrored.
                        return Ok(());
                    }
                    std::thread::sleep(std::time::Duration::from_millis(100));
                }
                if fresh() {
                    mirror.lock().expect("one user at a time").sync()?;
                }
            }
            Ok(())
        });
        let r = train();
        done.store(true, Ordering::Relaxed);
        (r, poll.join().expect("the mirror thread does not panic"))
    });
    let finish = || -> Result<()> {
        live?;
        let mut m = mirror.into_inner().expect("the thread is done");
        m.sync()?;
        if let Some(p) = m.path() {
            eprintln!(
                "TensorBoard: {} (tensorboard --logdir {})",
                p.display(),
                dir.display()
            );
        }
        Ok(())
    };
    match result {
        Ok(()) => finish(),
        Err(e @ Error::Stopped { .. }) => {
            if let Err(m) = finish() {
                eprintln!("warning: TensorBoard files: {m}");
            }
            Err(e)
        }
        Err(e) => Err(e),
    }
}
