//! `ductbench skrl-inputs`: the inputs of the skrl reference fixtures
//! ([`crate::experiment::skrl_fixture`]).

use crate::base::error::Result;
use std::path::PathBuf;

/// Arguments of `ductbench skrl-inputs`.
#[derive(Debug, clap::Args)]
#[command(
    long_about = "Write the inputs of the skrl 1.4.3 reference fixtures (for maintainers).\n\n\
For each case (ppo, sac, sac-variant) writes OUT/<case>/case.json (the learner section and \
sizes) and OUT/<case>/in_*.npy: the initial weights, a PPO rollout or a SAC replay with the \
sampled indices and noise, all recorded from ductbench's own env and streams. \
tests/fixtures/skrl/make.py then runs skrl on them and writes skrl_*.npy; the `skrl_fixture` \
tests replay the same inputs through our learners and compare.",
    after_help = "Example:\n  ductbench skrl-inputs --out tests/fixtures/skrl"
)]
pub struct SkrlInputsArgs {
    /// Output folder (created if missing; files of the same names are replaced).
    #[arg(long, value_name = "DIR", default_value = "tests/fixtures/skrl")]
    pub out: PathBuf,
    /// Also write our learners' results as ours_*.npy beside skrl's names (for inspection;
    /// the tests compute them themselves).
    #[arg(long)]
    pub with_ours: bool,
}

/// Runs `ductbench skrl-inputs`.
pub fn run(a: SkrlInputsArgs) -> Result<()> {
    let files = crate::experiment::skrl_fixture::write_inputs(&a.out, a.with_ours)?;
    eprintln!("wrote {} files under {}", files.len(), a.out.display());
    Ok(())
}
