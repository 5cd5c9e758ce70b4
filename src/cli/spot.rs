//! `ductbench verify --checkpoint K`: a spot check of a long profile. For each learner run of
//! the profile that has `K` among its checkpoints, the interval that ends at `K` is trained
//! again from the state at the checkpoint before it (`ckpt-<k'>.state`, from the first of the
//! state folders that holds it; from the start when `K` is the first checkpoint), and the rows of
//! `train.csv` and `checkpoints.csv` up to `K` are compared with the golden ones byte for byte:
//! minutes for one interval of a run that took hours. A run without that state is skipped,
//! saying so; if no run can be checked the command is refused (exit 2).

use crate::base::error::{Error, Result};
use crate::experiment::golden::diff_csv;
use crate::experiment::profile::{run_dir, Profile};
use crate::experiment::spec::{Algo, Spec};
use crate::learn::runfolder::TrainOptions;
use std::path::Path;

/// The checkpoints of a learner spec (none for the scripted pilot).
fn checkpoints(spec: &Spec) -> Vec<u64> {
    match spec.algo {
        Algo::Ppo => spec.ppo.checkpoints.iter().map(|&c| c as u64).collect(),
        Algo::Sac => spec.sac.checkpoints.clone(),
        Algo::Scripted => Vec::new(),
    }
}

/// The header and the rows of a CSV whose first column (update, timestep or checkpoint) is at
/// most `k`.
fn rows_upto(text: &str, k: u64) -> String {
    let mut out = String::new();
    for (i, line) in text.lines().enumerate() {
        let first = line.split(',').next().unwrap_or("");
        if i == 0 || first.parse::<u64>().is_ok_and(|v| v <= k) {
            out.push_str(line);
            out.push('\n');
        }
    }
    out
}

/// Runs the spot check of checkpoint `k` against `golden`, starting each run from its state in
/// the first folder of `states` that holds it, training in `tmp`; returns the runs checked, or
/// the first mismatch as [`Error::CheckFailed`] naming file, row and column.
pub fn spot_verify(
    profile: &Profile,
    golden: &Path,
    states: &[std::path::PathBuf],
    k: u64,
    threads: usize,
    tmp: &Path,
) -> Result<Vec<String>> {
    let mut checked = Vec::new();
    let mut skipped = Vec::new();
    let mut seen = Vec::new();
    for (_, spec) in &profile.specs {
        let cks = checkpoints(spec);
        if cks.is_empty() || seen.contains(&spec.name) {
            continue;
        }
        seen.push(spec.name.clone());
        if !cks.contains(&k) {
            skipped.push(format!(
                "{}: {k} is not one of its checkpoints {cks:?}",
                spec.name
            ));
            continue;
        }
        let prev = cks.iter().copied().filter(|&c| c < k).max().unwrap_or(0);
        let last = *cks.iter().max().expect("not empty");
        let mut absent = Vec::new();
        for &seed in &profile.seeds {
            let g = run_dir(golden, spec, seed);
            let d = run_dir(tmp, spec, seed);
            if !g.is_dir() {
                absent.push(seed.to_string());
                continue;
            }
            if prev > 0 {
                let name = format!("ckpt-{prev}.state");
                let looked: Vec<_> = states.iter().map(|s| run_dir(s, spec, seed)).collect();
                let Some(state) = looked.iter().map(|r| r.join(&name)).find(|p| p.is_file()) else {
                    let places: Vec<String> =
                        looked.iter().map(|r| r.display().to_string()).collect();
                    skipped.push(format!(
                        "{}: no {name} (the state at checkpoint {prev}) in {}",
                        spec.name,
                        places.join(" or ")
                    ));
                    continue;
                };
                std::fs::create_dir_all(&d).map_err(|source| Error::Write {
                    path: d.clone(),
                    source,
                })?;
                let id = crate::experiment::runs::run_identity(spec, seed);
                crate::learn::runfolder::record(&d, &id)?;
                let to = d.join(format!("ckpt-{prev}.state"));
                std::fs::copy(&state, &to).map_err(|source| Error::Write { path: to, source })?;
            }
            let t0 = std::time::Instant::now();
            let stop = (k < last).then_some(k as u32);
            crate::experiment::train::train_spec(
                spec,
                seed,
                TrainOptions {
                    threads,
                    resume: true,
                    stop_after_update: stop,
                    ..TrainOptions::new(&d)
                },
            )?;
            for f in ["train.csv", "checkpoints.csv"] {
                let want = crate::base::io::read_to_string(&g.join(f))?;
                let got = crate::base::io::read_to_string(&d.join(f))?;
                if let Some(m) = diff_csv(&rows_upto(&want, k), &got) {
                    return Err(Error::CheckFailed(format!(
                        "verify --checkpoint {k}: {} differs at row {}, column `{}`: golden {} \
                         vs re-derived {} (interval {prev}..{k} re-derived from the state at {prev})",
                        g.join(f).display(),
                        m.row,
                        m.column,
                        m.expected,
                        m.actual
                    )));
                }
            }
            checked.push(format!(
                "{} seed {seed}: {prev}..{k} identical ({:.1} s)",
                spec.name,
                t0.elapsed().as_secs_f64()
            ));
        }
        if !absent.is_empty() {
            skipped.push(format!(
                "{}: no run folder in {} for seed{} {}",
                spec.name,
                golden.display(),
                if absent.len() == 1 { "" } else { "s" },
                absent.join(", ")
            ));
        }
    }
    for s in &skipped {
        eprintln!("not checked: {s}");
    }
    if checked.is_empty() {
        return Err(Error::Usage(format!(
            "verify --profile {} --checkpoint {k}: no run could be checked ({})",
            profile.name,
            skipped.join("; ")
        )));
    }
    Ok(checked)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rows_up_to_a_checkpoint_keep_the_header() {
        let t = "update,x\n1,a\n2,b\n10,c\n";
        assert_eq!(rows_upto(t, 2), "update,x\n1,a\n2,b\n");
        assert_eq!(rows_upto(t, 0), "update,x\n");
        assert_eq!(rows_upto(t, 10), t);
    }
}
