//! `ductbench evaluate` (re-fly a run folder's checkpoints) and `ductbench robustness` (one
//! policy under the robustness suite). The work is in [`crate::experiment::reevaluate`] and
//! [`crate::experiment::robustness`]; this file reads the arguments and writes the outputs.

use crate::base::error::{Error, Result};
use crate::base::io::write_atomic;
use crate::experiment::fly::load_policy_file;
use crate::experiment::reevaluate::{evaluate_run, open_run};
use crate::experiment::robustness::run_suite;
use crate::experiment::spec::Spec;
use crate::learn::runfolder::RunId;
use std::path::{Path, PathBuf};

/// Arguments of `ductbench evaluate`.
#[derive(Debug, clap::Args)]
#[command(
    after_help = "Writes OUT/eval.csv (checkpoint,env_steps, then the checkpoints.csv metric \
columns with each rate's Wilson 95% interval, spec_hash of the evaluation spec, crate_version) \
and OUT/spec.toml (the evaluation spec). Every checkpoint flies the same evaluation ducts of the \
run's seed; the bytes do not depend on --threads. Bad input (no run folder, no policies, a \
policy of another spec, an unknown --set key) exits 2 and writes nothing."
)]
pub struct EvaluateArgs {
    /// Run folder written by `ductbench train` (run.id, spec.toml, checkpoints.csv,
    /// ckpt-<k>.policy).
    #[arg(long, value_name = "DIR")]
    pub run: PathBuf,
    /// Evaluation episodes per checkpoint, 1..=100000 (default: the run spec's
    /// `eval.episodes`).
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=100_000))]
    pub episodes: Option<u32>,
    /// Override a field of the run's spec for the evaluation, `section.field=value`
    /// (repeatable), e.g. `--set vehicle.mass_kg=0.0297`.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// Checkpoints flown at once (the bytes do not depend on it).
    #[arg(long, default_value_t = 2, value_parser = clap::value_parser!(u32).range(1..=256))]
    pub threads: u32,
    /// Output folder.
    #[arg(long)]
    pub out: PathBuf,
}

/// Runs `ductbench evaluate`.
pub fn run_evaluate(a: EvaluateArgs) -> Result<()> {
    let run = open_run(&a.run, a.episodes, &a.set)?;
    let spec_path = a.run.join("spec.toml");
    let text = crate::flight::catch_duct_failure(&spec_path, || {
        Ok(evaluate_run(&run, a.threads as usize))
    })?;
    let spec_toml = toml::to_string(&run.spec).expect("a spec serialises to TOML");
    write_atomic(&a.out.join("spec.toml"), spec_toml.as_bytes())?;
    write_atomic(&a.out.join("eval.csv"), text.as_bytes())?;
    println!(
        "wrote {} ({} checkpoints x {} episodes, evaluation spec hash {})",
        a.out.join("eval.csv").display(),
        run.checkpoints.len(),
        run.spec.eval.episodes,
        run.spec.hash()
    );
    Ok(())
}

/// Arguments of `ductbench robustness`.
#[derive(Debug, clap::Args)]
#[command(
    after_help = "The suite (robustness-v1), one row each: nominal; mass +10% and -10%; kf +10% \
and -10%; motor lag 20 ms and 50 ms; drag; wall effect; observation noise (sigma 0.01 per block \
in observation units); one step of action latency; 3D ducts. Writes OUT/robustness.csv: \
suite,perturbation, then the metric columns with each rate's Wilson 95% interval, the \
spec_hash of the perturbed spec, crate_version. The bytes do not depend on --threads."
)]
pub struct RobustnessArgs {
    /// A saved policy, `RUN/ckpt-<k>.policy`.
    #[arg(long, value_name = "FILE")]
    pub policy: PathBuf,
    /// The spec the policy was trained on (default: spec.toml beside the policy).
    #[arg(long, value_name = "FILE")]
    pub spec: Option<PathBuf>,
    /// Master seed of the evaluation ducts (default: the seed in run.id beside the policy).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Evaluation episodes per perturbation, 1..=100000 (default 500).
    #[arg(long, default_value_t = 500, value_parser = clap::value_parser!(u32).range(1..=100_000))]
    pub episodes: u32,
    /// Perturbations flown at once (the bytes do not depend on it).
    #[arg(long, default_value_t = 2, value_parser = clap::value_parser!(u32).range(1..=256))]
    pub threads: u32,
    /// Output folder.
    #[arg(long)]
    pub out: PathBuf,
}

fn beside(policy: &Path, name: &str) -> PathBuf {
    policy.parent().unwrap_or_else(|| Path::new(".")).join(name)
}

/// Runs `ductbench robustness`.
pub fn run_robustness(a: RobustnessArgs) -> Result<()> {
    let spec_path = a
        .spec
        .clone()
        .unwrap_or_else(|| beside(&a.policy, "spec.toml"));
    let spec = Spec::load(&spec_path)?;
    let seed = match a.seed {
        Some(s) => s,
        None => match RunId::read(&beside(&a.policy, "."))? {
            Some(id) => id.seed,
            None => {
                return Err(Error::Usage(format!(
                    "{}: no run.id beside the policy to take the seed from; give --seed",
                    a.policy.display()
                )))
            }
        },
    };
    let policy = load_policy_file(&a.policy)?;
    let text = crate::flight::catch_duct_failure(&spec_path, || {
        run_suite(&spec, policy.as_ref(), seed, a.episodes, a.threads as usize)
    })?;
    write_atomic(&a.out.join("robustness.csv"), text.as_bytes())?;
    println!(
        "wrote {} ({} perturbations x {} episodes, seed {seed})",
        a.out.join("robustness.csv").display(),
        crate::experiment::robustness::suite().len(),
        a.episodes
    );
    Ok(())
}
