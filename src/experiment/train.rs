//! Training one spec × seed into its run folder: the learner the spec names, evaluated at its
//! checkpoints on the spec's evaluation ducts (`ductbench train`, `reproduce`, `run`, the spot
//! checks).

use crate::base::error::{Error, Result};
use crate::experiment::spec::{Algo, Spec};
use crate::flight::DuctFlight;
use crate::learn::policy::MeanPolicy;
use crate::learn::ppo::train::train_ppo;
use crate::learn::runfolder::TrainOptions;
use std::path::Path;

/// Trains `spec` with `seed` (the learner the spec names) into `opts.out_dir`, which must be
/// new, empty or hold this run, or, with `opts.force`, hold other files and no run
/// ([`crate::learn::runfolder`]); the rest of `opts`: threads, resume, progress, and
/// [`TrainOptions::stop_after_update`] (return after that update (PPO) or timestep (SAC),
/// leaving a stopped run: rows up to there, no `done`). The spec's hash and TOML replace
/// `opts.spec_hash` and `opts.spec_toml`.
pub fn train_spec(spec: &Spec, seed: u64, mut opts: TrainOptions) -> Result<()> {
    let env = DuctFlight::new(&spec.flight());
    opts.spec_hash = spec.hash();
    opts.spec_toml = toml::to_string(spec).ok();
    match spec.algo {
        Algo::Ppo => {
            let mut ev =
                |p: &MeanPolicy, _k: u32| crate::experiment::eval::eval_columns(&env, p, seed);
            train_ppo(&env, &spec.ppo, seed, &opts, &mut ev)?;
            Ok(())
        }
        Algo::Sac => {
            // The replay buffer grows to min(buffer_size, timesteps × num_envs) transitions of
            // (obs, action, reward, next obs) f32 and one flag byte.
            let c = &spec.sac;
            let n = c
                .buffer_size
                .min(c.timesteps.saturating_mul(c.num_envs as u64));
            let row = (2 * crate::flight::OBS_DIM + crate::flight::ACT_DIM + 1) as u64 * 4 + 1;
            crate::base::io::check_memory(
                Path::new(&format!("spec {}", spec.name)),
                "sac.buffer_size",
                c.buffer_size.to_string(),
                n.saturating_mul(row),
            )?;
            let mut ev =
                |p: &MeanPolicy, _k: u32| crate::experiment::eval::eval_columns(&env, p, seed);
            crate::learn::sac::train::train_sac(&env, &spec.sac, seed, &opts, &mut ev)?;
            Ok(())
        }
        Algo::Scripted => Err(Error::Invalid {
            path: "<spec>".into(),
            field: "algo".into(),
            value: "\"scripted\"".into(),
            allowed:
                "\"ppo\" or \"sac\" (fly the scripted pilot with `ductbench fly --policy scripted`)"
                    .into(),
        }),
    }
}
