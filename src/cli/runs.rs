//! What every command that runs a profile's (spec, seed) asks of its run folder: its identity
//! and whether it is complete (`reproduce`, `verify`, `run`, `report`).

use crate::experiment::spec::{Algo, Spec};
use crate::learn::runfolder::RunId;
use std::path::Path;

/// Is the run of `spec` in `dir` complete?
pub fn run_complete(spec: &Spec, dir: &Path) -> bool {
    match spec.algo {
        Algo::Scripted => dir.join("eval.csv").is_file(),
        _ => crate::learn::runfolder::is_complete(dir),
    }
}

/// The identity of the run of `spec` with `seed` ([`crate::learn::runfolder`]).
pub fn run_identity(spec: &Spec, seed: u64) -> RunId {
    RunId::new(
        &spec.hash(),
        seed,
        crate::experiment::report::algo_label(spec),
    )
}

/// Does `dir` hold the complete run of `spec` with `seed`, its identity recorded? A folder
/// recording another identity is an error ([`RunId::check`]); a missing or unfinished run,
/// or one without `run.id`, is `Ok(false)`.
pub fn recorded_complete(spec: &Spec, seed: u64, dir: &Path) -> crate::base::error::Result<bool> {
    run_identity(spec, seed).check(dir)?;
    Ok(RunId::read(dir)?.is_some() && run_complete(spec, dir))
}

/// The seconds a learner run spent training: the sum of its `timing.csv` per-row seconds
/// (`update_s` for PPO, `interval_s` for SAC; evaluations and state writes excluded). It
/// spans every invocation that made the run (`train --resume`, a requeued task), where
/// `wallclock_s.txt` holds only the last one's. `None` without a readable `timing.csv`.
pub fn training_seconds(dir: &Path) -> Option<f64> {
    let csv = crate::experiment::doc::Csv::read(&dir.join("timing.csv")).ok()?;
    let col = ["update_s", "interval_s"]
        .into_iter()
        .find(|c| csv.header.iter().any(|h| h == c))?;
    let mut sum = 0.0;
    for r in 0..csv.rows.len() {
        sum += csv.cell(r, col)?.parse::<f64>().ok()?;
    }
    Some(sum)
}

/// The provenance cell of a run's time: `wallclock_s.txt` (the last invocation's wall-clock)
/// and, for a learner, [`training_seconds`]; `?` when neither is there.
pub fn run_seconds_cell(dir: &Path) -> String {
    let wall = crate::base::io::read_to_string(&dir.join("wallclock_s.txt"))
        .ok()
        .and_then(|t| t.trim().parse::<f64>().ok());
    match (wall, training_seconds(dir)) {
        (Some(w), Some(t)) => format!("{w:.1} s wall-clock, {t:.1} s training (timing.csv)"),
        (Some(w), None) => format!("{w:.1} s wall-clock"),
        (None, Some(t)) => format!("{t:.1} s training (timing.csv)"),
        (None, None) => "?".into(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn training_seconds_sum_the_timing_column_of_either_learner() {
        let d = std::env::temp_dir().join(format!("ductbench-runs-{}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        std::fs::write(
            d.join("timing.csv"),
            "update,env_steps,rollout_s,learn_s,update_s,env_steps_per_s,spec_hash,crate_version\n\
             1,10,0.5,1.0,1.5,6.6,h,v\n2,20,0.5,2.0,2.5,4.0,h,v\n",
        )
        .unwrap();
        assert_eq!(training_seconds(&d), Some(4.0));
        assert_eq!(run_seconds_cell(&d), "4.0 s training (timing.csv)");
        std::fs::write(d.join("wallclock_s.txt"), "9.25\n").unwrap();
        assert_eq!(
            run_seconds_cell(&d),
            "9.2 s wall-clock, 4.0 s training (timing.csv)"
        );
        std::fs::write(
            d.join("timing.csv"),
            "timestep,env_steps,interval_s,env_steps_per_s,grad_steps_per_s,spec_hash,crate_version\n\
             1000,4096000,14.25,1.0,2.0,h,v\n",
        )
        .unwrap();
        assert_eq!(training_seconds(&d), Some(14.25));
        let _ = std::fs::remove_dir_all(&d);
    }
}
