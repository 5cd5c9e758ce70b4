//! Re-evaluation of a finished (or running) run folder without training (`ductbench evaluate`):
//! every saved checkpoint policy flies the evaluation ducts again, with as many episodes as
//! asked and any spec field overridden, into one `eval.csv`.
//!
//! The evaluation spec is the run folder's `spec.toml` with the overrides applied and
//! `eval.episodes` set; its hash is the `spec_hash` column. Every checkpoint flies the same
//! ducts (episodes `0..N` of the run seed's evaluation stream), one checkpoint per thread at a
//! time, and the rows are written in checkpoint order: the bytes do not depend on `threads`.

use crate::base::error::{Error, Result};
use crate::experiment::eval::{evaluate, Metrics};
use crate::experiment::spec::{Algo, Spec};
use crate::flight::DuctFlight;
use crate::learn::policy::MeanPolicy;
use crate::learn::runfolder::RunId;
use std::path::{Path, PathBuf};

/// One saved checkpoint of a run folder: its index, its env steps (from `checkpoints.csv`), its
/// policy file and the policy read from it.
#[derive(Clone, Debug, PartialEq)]
pub struct SavedCheckpoint {
    /// The checkpoint (PPO update or SAC timestep).
    pub checkpoint: u32,
    /// Env steps at the checkpoint.
    pub env_steps: u64,
    /// `ckpt-<k>.policy`.
    pub path: PathBuf,
    /// Its policy (checked against the spec's network).
    pub policy: MeanPolicy,
}

/// A run folder opened for re-evaluation: its identity, its spec (as recorded, and for the
/// evaluation) and its saved checkpoints in increasing order.
pub struct RunToEvaluate {
    /// `run.id`.
    pub id: RunId,
    /// The evaluation spec (the run's spec, overrides applied, `eval.episodes` set).
    pub spec: Spec,
    /// The checkpoints with a saved policy.
    pub checkpoints: Vec<SavedCheckpoint>,
}

fn bad(dir: &Path, field: &str, value: impl Into<String>, allowed: impl Into<String>) -> Error {
    Error::Invalid {
        path: dir.to_path_buf(),
        field: field.into(),
        value: value.into(),
        allowed: allowed.into(),
    }
}

/// The saved policies of `dir` (`ckpt-<k>.policy`), in increasing `k`.
pub fn saved_policies(dir: &Path) -> Vec<(u32, PathBuf)> {
    let mut ks: Vec<(u32, PathBuf)> = std::fs::read_dir(dir)
        .into_iter()
        .flatten()
        .flatten()
        .filter_map(|e| {
            let name = e.file_name().into_string().ok()?;
            let k = name
                .strip_prefix("ckpt-")?
                .strip_suffix(".policy")?
                .parse()
                .ok()?;
            Some((k, e.path()))
        })
        .collect();
    ks.sort_unstable();
    ks
}

/// Opens `dir` for re-evaluation. Refused (exit 2, naming the file and what is expected): a
/// folder without `run.id` or `spec.toml`, a `spec.toml` whose hash is not the one `run.id`
/// records (a policy of another spec), a scripted run, a folder with no `ckpt-<k>.policy`, a
/// policy whose network is not the spec's learner's, a checkpoint without its
/// `checkpoints.csv` row, a bad override.
pub fn open_run(dir: &Path, episodes: Option<u32>, sets: &[String]) -> Result<RunToEvaluate> {
    let id = RunId::read(dir)?.ok_or_else(|| {
        bad(
            &dir.join("run.id"),
            "run.id",
            "(missing)",
            "a run folder written by `ductbench train` (run.id, spec.toml, ckpt-<k>.policy)",
        )
    })?;
    let spec_path = dir.join("spec.toml");
    let recorded = Spec::load(&spec_path)?;
    if recorded.hash() != id.spec_hash {
        return Err(bad(
            &spec_path,
            "spec_hash",
            recorded.hash(),
            format!(
                "the hash run.id records, {} (the policies were trained on another spec)",
                id.spec_hash
            ),
        ));
    }
    let hidden = match recorded.algo {
        Algo::Ppo => recorded.ppo.hidden.clone(),
        Algo::Sac => recorded.sac.hidden.clone(),
        Algo::Scripted => {
            return Err(bad(
                &spec_path,
                "algo",
                "\"scripted\"",
                "\"ppo\" or \"sac\" (a scripted run has no policies: use `ductbench fly`)",
            ))
        }
    };
    let mut spec = Spec::load_with(&spec_path, sets)?;
    if let Some(n) = episodes {
        spec.eval.episodes = n;
        spec.validate_at(&spec_path)?;
    }
    let policies = saved_policies(dir);
    if policies.is_empty() {
        return Err(bad(
            dir,
            "ckpt-<k>.policy",
            "(none)",
            "at least one saved checkpoint policy",
        ));
    }
    let steps = checkpoint_env_steps(&dir.join("checkpoints.csv"))?;
    let mut checkpoints = Vec::with_capacity(policies.len());
    for (k, path) in policies {
        let p = MeanPolicy::load(&path)?;
        let want: Vec<usize> = std::iter::once(crate::flight::OBS_DIM)
            .chain(hidden.iter().map(|&h| h as usize))
            .chain(std::iter::once(crate::flight::ACT_DIM))
            .collect();
        if p.actor.sizes() != want.as_slice() {
            return Err(bad(
                &path,
                "layer sizes",
                format!("{:?}", p.actor.sizes()),
                format!(
                    "{want:?}, the network of {} (a policy of another spec)",
                    spec_path.display()
                ),
            ));
        }
        let env_steps = steps
            .iter()
            .find(|(c, _)| *c == k)
            .map(|x| x.1)
            .ok_or_else(|| {
                bad(
                    &dir.join("checkpoints.csv"),
                    "checkpoint",
                    k.to_string(),
                    format!("a row for every saved policy ({} has none)", path.display()),
                )
            })?;
        checkpoints.push(SavedCheckpoint {
            checkpoint: k,
            env_steps,
            path,
            policy: p,
        });
    }
    Ok(RunToEvaluate {
        id,
        spec,
        checkpoints,
    })
}

/// `(checkpoint, env_steps)` of every row of a `checkpoints.csv`.
fn checkpoint_env_steps(path: &Path) -> Result<Vec<(u32, u64)>> {
    let mut r = csv::ReaderBuilder::new()
        .has_headers(true)
        .from_path(path)
        .map_err(|e| Error::Parse {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
    let mut out = Vec::new();
    for (i, rec) in r.records().enumerate() {
        let rec = rec.map_err(|e| Error::Parse {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
        let cell = |j: usize| rec.get(j).unwrap_or("").trim().to_string();
        let (c, s) = (cell(0), cell(1));
        match (c.parse(), s.parse()) {
            (Ok(c), Ok(s)) => out.push((c, s)),
            _ => {
                return Err(Error::Parse {
                    path: path.to_path_buf(),
                    message: format!(
                        "row {}: checkpoint `{c}` and env_steps `{s}` must be integers",
                        i + 1
                    ),
                })
            }
        }
    }
    Ok(out)
}

/// The header of `evaluate`'s `eval.csv`: `checkpoint,env_steps`, then [`Metrics::header`].
pub fn eval_header() -> String {
    format!("checkpoint,env_steps,{}\n", Metrics::header())
}

/// Flies every checkpoint of `run` on `threads` threads (≥ 1) and returns `eval.csv`'s text:
/// one row per checkpoint, in checkpoint order, the same bytes for any `threads`.
pub fn evaluate_run(run: &RunToEvaluate, threads: usize) -> String {
    let env = DuctFlight::new(&run.spec.flight());
    let hash = run.spec.hash();
    let rows = crate::base::work::map_in_order(run.checkpoints.len(), threads, |i| {
        let c = &run.checkpoints[i];
        let (m, _) = evaluate(&env, &c.policy, run.id.seed);
        format!("{},{},{}\n", c.checkpoint, c.env_steps, m.csv(&hash))
    });
    eval_header() + &rows.concat()
}
