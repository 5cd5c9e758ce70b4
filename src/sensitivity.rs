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

use crate::error::Result;
use crate::profile::{run_dir, Profile, Role};
use crate::report::{Block, Csv};
use crate::spec::Spec;
use crate::stats::{iqm, mean, summarize};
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
        values,
    })
}

/// Index of the rule's pick among `rows` and whether it passed: the first passing
/// non-control row, else the non-control row with the highest mean finish rate (first on
/// ties).
pub fn pick(rows: &[CandidateRow]) -> (usize, bool) {
    if let Some(i) = rows.iter().position(|r| !r.control && r.passes()) {
        return (i, true);
    }
    let mut best = None::<(usize, f64)>;
    for (i, r) in rows.iter().enumerate().filter(|(_, r)| !r.control) {
        let f = mean(r.get("finish_rate"));
        if best.is_none_or(|(_, b)| f > b) {
            best = Some((i, f));
        }
    }
    (best.map(|b| b.0).unwrap_or(0), false)
}

/// The section's blocks and the picked spec.
pub fn section<'a>(out: &Path, prof: &'a Profile) -> Result<(Vec<Block>, &'a Spec)> {
    let mut rows = Vec::new();
    for s in prof.of(Role::Ppo) {
        rows.push(candidate(out, s, &prof.seeds, false)?);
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
        crate::eval::LOITER_SPEED_M_S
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
            crate::hash::fnv1a64(format!("sensitivity/{}", r.spec.name).as_bytes()),
        );
        table.push(vec![
            format!("`{}`", r.spec.name),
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
    b.push(Block::Para(if passed {
        format!("**Decision:** `{name}` is the first candidate that passes the rule.")
    } else {
        let mut by_fin: Vec<usize> = (0..rows.len()).filter(|&i| !rows[i].control).collect();
        by_fin.sort_by(|&a, &b| {
            mean(rows[b].get("finish_rate")).total_cmp(&mean(rows[a].get("finish_rate")))
        });
        let two: Vec<String> = by_fin
            .iter()
            .take(2)
            .map(|&i| format!("`{}`", rows[i].spec.name))
            .collect();
        format!(
            "**Decision: no candidate passes.** The rule's next step is to double the batch once (same 500 \
             updates) and rerun the two best by mean finish rate ({}); until then `{name}`, the best by mean \
             finish rate, is shown below, and the paper's PPO claim is **not reproduced** at this budget.",
            two.join(", ")
        )
    }));
    Ok((b, rows[k].spec))
}
