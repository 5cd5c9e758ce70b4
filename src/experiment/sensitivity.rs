//! The Sensitivity section of a sweep profile's report: one row per PPO candidate (and
//! control) over its seeds, and the decision rule applied to them.
//!
//! The rule (fixed before any run): a candidate **passes** when, over the last two
//! checkpoints, the interquartile mean over seeds of the finish rate is ≥ [`PASS_FINISH`] and
//! that of wall collisions ≤ [`PASS_COLLISIONS`]. "Over the last two checkpoints" is read as:
//! each seed's mean of its last two checkpoint rows, then the IQM over seeds. Among those that
//! pass, the first in the profile's candidate order is picked (the profile lists them fewest
//! departures first); controls are never picked. When none passes, the best by mean finish
//! rate is shown as the provisional pick and the section names the rule's next step.

use crate::base::error::Result;
use crate::experiment::doc::{Block, Csv};
use crate::experiment::profile::{run_dir, Profile, Role};
use crate::experiment::spec::Spec;
use crate::experiment::stats::{iqm, mean, summarize};
use std::path::Path;

/// Least IQM finish rate to pass.
pub const PASS_FINISH: f64 = 0.9;
/// Most IQM wall collisions per episode to pass.
pub const PASS_COLLISIONS: f64 = 0.05;

/// One candidate's numbers: per metric, each seed's mean over the last two checkpoints.
#[derive(Clone, Debug)]
pub struct CandidateRow<'a> {
    /// The spec.
    pub spec: &'a Spec,
    /// A control (never picked)?
    pub control: bool,
    /// A second-stage rerun (the profile's `rerun`)?
    pub rerun: bool,
    /// metric → per-seed values.
    pub values: Vec<(&'static str, Vec<f64>)>,
}

/// The metrics of the table, from `checkpoints.csv`.
pub const METRICS: [&str; 7] = [
    "finish_rate",
    "avg_collisions",
    "avg_violations",
    "timeout_rate",
    "avg_waypoints_passed",
    "avg_reward",
    "loiter_fraction",
];

impl CandidateRow<'_> {
    /// The per-seed values of `metric`.
    pub fn get(&self, metric: &str) -> &[f64] {
        self.values
            .iter()
            .find(|(m, _)| *m == metric)
            .map(|(_, v)| v.as_slice())
            .unwrap_or(&[])
    }
    /// Passes the rule.
    pub fn passes(&self) -> bool {
        iqm(self.get("finish_rate")) >= PASS_FINISH
            && iqm(self.get("avg_collisions")) <= PASS_COLLISIONS
    }
}

/// Reads one spec's row from the run folders under `out`.
pub fn candidate<'a>(
    out: &Path,
    spec: &'a Spec,
    seeds: &[u64],
    control: bool,
) -> Result<CandidateRow<'a>> {
    let mut values: Vec<(&'static str, Vec<f64>)> =
        METRICS.iter().map(|m| (*m, Vec::new())).collect();
    for &s in seeds {
        let c = Csv::read(&run_dir(out, spec, s).join("checkpoints.csv"))?;
        for (m, v) in values.iter_mut() {
            let col = c.col(m);
            let last2 = &col[col.len().saturating_sub(2)..];
            v.push(mean(last2));
        }
    }
    Ok(CandidateRow {
        spec,
        control,
        rerun: false,
        values,
    })
}

/// The non-control rows, best first by mean finish rate, ties by mean waypoints passed, then
/// in profile order.
pub fn ranked(rows: &[CandidateRow]) -> Vec<usize> {
    let mut v: Vec<usize> = (0..rows.len()).filter(|&i| !rows[i].control).collect();
    let key = |i: usize| {
        (
            mean(rows[i].get("finish_rate")),
            mean(rows[i].get("avg_waypoints_passed")),
        )
    };
    v.sort_by(|&a, &b| {
        let (ka, kb) = (key(a), key(b));
        kb.0.total_cmp(&ka.0).then(kb.1.total_cmp(&ka.1))
    });
    v
}

/// Index of the rule's pick among `rows` and whether it passed: the first passing
/// non-control row, else the first of [`ranked`] among the reruns (where there are any) or
/// among all.
pub fn pick(rows: &[CandidateRow]) -> (usize, bool) {
    if let Some(i) = rows.iter().position(|r| !r.control && r.passes()) {
        return (i, true);
    }
    let r = ranked(rows);
    let best = r
        .iter()
        .copied()
        .find(|&i| rows[i].rerun)
        .or(r.first().copied());
    (best.unwrap_or(0), false)
}

/// The section's blocks and the picked spec.
pub fn section<'a>(out: &Path, prof: &'a Profile) -> Result<(Vec<Block>, &'a Spec)> {
    let mut rows = Vec::new();
    for s in prof.of(Role::Ppo) {
        let mut r = candidate(out, s, &prof.seeds, false)?;
        r.rerun = prof.rerun.contains(&s.name);
        rows.push(r);
    }
    for s in prof.of(Role::Control) {
        rows.push(candidate(out, s, &prof.seeds, true)?);
    }
    let (k, passed) = pick(&rows);
    let mut b = vec![Block::Heading(2, "Sensitivity: the MDP sweep".into())];
    b.push(Block::Para(format!(
        "Every PPO candidate × {} seeds ({}); each cell is over seeds of each seed's mean over its last two \
         checkpoints. **Rule** (fixed before any run): a candidate passes when the IQM over seeds of the finish \
         rate is ≥ {PASS_FINISH} and that of wall collisions per episode ≤ {PASS_COLLISIONS}; among those that \
         pass, the first in the order listed (fewest departures first) is the default; controls are never \
         picked. Loiter: the fraction of evaluation steps with speed along the duct below {} m/s.",
        prof.seeds.len(),
        prof.seeds.iter().map(|s| s.to_string()).collect::<Vec<_>>().join(", "),
        crate::experiment::eval::LOITER_SPEED_M_S
    )));
    let header = [
        "Candidate",
        "Departure",
        "Finish rate IQM [95% CI]",
        "Wall collisions IQM",
        "Violations",
        "Timeouts",
        "Waypoints",
        "Return",
        "Loiter",
        "Passes",
        "Picked",
    ];
    let mut table = Vec::new();
    for (i, r) in rows.iter().enumerate() {
        let fin = summarize(
            r.get("finish_rate"),
            crate::base::hash::fnv1a64(format!("sensitivity/{}", r.spec.name).as_bytes()),
        );
        table.push(vec![
            format!(
                "`{}`{}",
                r.spec.name,
                if r.rerun {
                    " (rerun, larger batch)"
                } else {
                    ""
                }
            ),
            r.spec.description.clone(),
            format!("{:.2} [{:.2}, {:.2}]", fin.iqm, fin.ci_lo, fin.ci_hi),
            format!("{:.2}", iqm(r.get("avg_collisions"))),
            format!("{:.2}", mean(r.get("avg_violations"))),
            format!("{:.2}", mean(r.get("timeout_rate"))),
            format!(
                "{:.1}/{}",
                mean(r.get("avg_waypoints_passed")),
                r.spec.duct.segments
            ),
            format!("{:.0}", mean(r.get("avg_reward"))),
            format!("{:.2}", mean(r.get("loiter_fraction"))),
            if r.control {
                "control".into()
            } else if r.passes() {
                "yes".into()
            } else {
                "no".into()
            },
            if i == k {
                "**picked**".into()
            } else {
                String::new()
            },
        ]);
    }
    b.push(Block::Table(
        header.iter().map(|s| s.to_string()).collect(),
        table,
    ));
    let name = &rows[k].spec.name;
    let reran = rows.iter().any(|r| r.rerun);
    b.push(Block::Para(if passed {
        format!("**Decision:** `{name}` is the first candidate that passes the rule.")
    } else if reran {
        format!(
            "**Decision: no candidate passes, at either batch.** By the rule, `{name}`, the best rerun by mean \
             finish rate (ties by mean waypoints passed), becomes the default, and the paper's PPO claim is \
             **not reproduced**."
        )
    } else {
        let two: Vec<String> = ranked(&rows)
            .iter()
            .take(2)
            .map(|&i| format!("`{}`", rows[i].spec.name))
            .collect();
        format!(
            "**Decision: no candidate passes.** The rule's next step is to double the batch once (same 500 \
             updates) and rerun the two best by mean finish rate, ties broken by mean waypoints passed ({}); until \
             then `{name}`, the best by that order, is shown below, and the paper's PPO claim is **not reproduced** at this budget.",
            two.join(", ")
        )
    }));
    Ok((b, rows[k].spec))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row<'a>(
        spec: &'a Spec,
        fin: &[f64],
        col: &[f64],
        wp: f64,
        control: bool,
    ) -> CandidateRow<'a> {
        CandidateRow {
            spec,
            control,
            rerun: false,
            values: vec![
                ("finish_rate", fin.to_vec()),
                ("avg_collisions", col.to_vec()),
                ("avg_waypoints_passed", vec![wp; fin.len()]),
            ],
        }
    }

    #[test]
    fn the_rule_passes_on_iqm_and_picks_in_order_else_the_best_by_finish_then_waypoints() {
        let s = Spec::default();
        // IQM of [0.8, 0.95, 1.0] over 3 seeds: 0.25·0.8 … weights 0.25, 1, 0.25 → 0.9333.
        let pass = row(&s, &[0.8, 0.95, 1.0], &[0.0, 0.1, 0.0], 7.0, false);
        assert!(pass.passes());
        let few = row(&s, &[0.5, 0.95, 1.0], &[0.0, 0.0, 0.0], 7.0, false);
        assert!(!few.passes(), "IQM {}", iqm(few.get("finish_rate")));
        let crashy = row(&s, &[1.0, 1.0, 1.0], &[0.1, 0.1, 0.0], 7.0, false);
        assert!(!crashy.passes());
        let ctrl = row(&s, &[1.0, 1.0, 1.0], &[0.0, 0.0, 0.0], 7.0, true);
        // A control never counts; the first passing candidate in order wins.
        assert_eq!(
            pick(&[ctrl.clone(), few.clone(), pass.clone(), pass.clone()]),
            (2, true)
        );
        // None passes: the best by mean finish rate, ties by waypoints, then order.
        let a = row(&s, &[0.0, 0.0, 0.0], &[1.0; 3], 2.0, false);
        let b = row(&s, &[0.0, 0.0, 0.0], &[1.0; 3], 3.5, false);
        let c = row(&s, &[0.1, 0.0, 0.0], &[1.0; 3], 1.0, false);
        assert_eq!(pick(&[a.clone(), b.clone(), ctrl.clone()]), (1, false));
        assert_eq!(pick(&[a.clone(), b.clone(), c.clone()]), (2, false));
        assert_eq!(ranked(&[a.clone(), b.clone(), c.clone()]), vec![2, 1, 0]);
        // After a rerun stage, the pick is the best rerun even if a first-stage row ranks higher.
        let mut r = a.clone();
        r.rerun = true;
        assert_eq!(pick(&[c, b, r]), (2, false));
    }
}
