//! The per-checkpoint metrics of one learner spec over all seeds, read by column name from the
//! CSVs of its run (or golden) folders: what the report's tables and the claims read.

use crate::base::error::Result;
use crate::experiment::doc::Csv;
use crate::experiment::profile::run_dir;
use crate::experiment::spec::Spec;
use crate::experiment::stats::mean;
use std::collections::BTreeMap;
use std::path::Path;

/// The per-checkpoint metrics of one learner spec over all seeds.
#[derive(Clone, Debug)]
pub struct LearnerData {
    /// Checkpoint labels (updates or timesteps).
    pub checkpoints: Vec<f64>,
    /// Env steps per checkpoint (first seed's).
    pub env_steps: Vec<f64>,
    /// metric ([`TABLE_METRICS`] and `avg_violations`) → per checkpoint → values over seeds.
    pub metrics: BTreeMap<String, Vec<Vec<f64>>>,
    /// Per checkpoint → evaluation episodes of each seed (NaN where its CSV predates the
    /// `eval_episodes` column).
    pub eval_episodes: Vec<Vec<f64>>,
}

impl LearnerData {
    /// The mean over seeds of `metric` per checkpoint; empty when absent.
    pub fn means(&self, metric: &str) -> Vec<f64> {
        self.metrics
            .get(metric)
            .map(|v| v.iter().map(|x| mean(x)).collect())
            .unwrap_or_default()
    }

    /// The episodes of the rate `metric` (one of [`crate::experiment::eval::RATE_COLUMNS`]) pooled over the seeds and
    /// `checkpoints` (indices), as (k, n): k = Σ round(rate · eval_episodes), n = Σ
    /// eval_episodes. None where any of them lacks the rate or its episode count (an old CSV),
    /// or n = 0.
    pub fn pooled(
        &self,
        metric: &str,
        checkpoints: impl IntoIterator<Item = usize>,
    ) -> Option<(u64, u64)> {
        let rates = self.metrics.get(metric)?;
        let (mut k, mut n) = (0, 0);
        for c in checkpoints {
            let (r, e) = (rates.get(c)?, self.eval_episodes.get(c)?);
            if r.len() != e.len() {
                return None;
            }
            for (&r, &e) in r.iter().zip(e) {
                if !(r.is_finite() && e.is_finite() && e >= 1.0) {
                    return None;
                }
                let e = e.round() as u64;
                k += ((r * e as f64).round().max(0.0) as u64).min(e);
                n += e;
            }
        }
        (n > 0).then_some((k, n))
    }
}

/// Metrics shown in the tables, with their labels.
pub const TABLE_METRICS: [(&str, &str); 6] = [
    ("avg_reward", "Average reward"),
    ("avg_waypoints_passed", "Avg. waypoints passed"),
    ("avg_collisions", "Avg. collisions / episode"),
    ("finish_rate", "Course finish rate"),
    ("avg_deviation_m", "Average deviation (m)"),
    ("max_deviation_m", "Maximum deviation (m)"),
];

/// Reads `checkpoints.csv` of every seed of a learner spec.
pub fn learner_data(out: &Path, spec: &Spec, seeds: &[u64]) -> Result<LearnerData> {
    read_seeds(out, spec, seeds, "checkpoints.csv")
}

/// Reads `file` of every seed of `spec`, a row per checkpoint (as many as the first seed's).
pub fn read_seeds(out: &Path, spec: &Spec, seeds: &[u64], file: &str) -> Result<LearnerData> {
    let mut d = LearnerData {
        checkpoints: Vec::new(),
        env_steps: Vec::new(),
        metrics: BTreeMap::new(),
        eval_episodes: Vec::new(),
    };
    for (i, &s) in seeds.iter().enumerate() {
        let c = Csv::read(&run_dir(out, spec, s).join(file))?;
        if i == 0 {
            d.checkpoints = c.col("checkpoint");
            d.env_steps = c.col("env_steps");
            d.eval_episodes = vec![Vec::new(); c.rows.len()];
        }
        let eps = c.col("eval_episodes");
        for (k, e) in d.eval_episodes.iter_mut().enumerate() {
            e.push(eps.get(k).copied().unwrap_or(f64::NAN));
        }
        for m in TABLE_METRICS
            .iter()
            .map(|(m, _)| *m)
            .chain(["avg_violations"])
        {
            let col = c.col(m);
            if col.is_empty() && m == "avg_violations" {
                continue; // a CSV from before the column existed
            }
            let e = d
                .metrics
                .entry(m.to_string())
                .or_insert_with(|| vec![Vec::new(); d.eval_episodes.len()]);
            for (k, v) in col.into_iter().enumerate().take(e.len()) {
                e[k].push(v);
            }
        }
    }
    Ok(d)
}
