//! The report's *SAC variants* section: the paper's SAC at the paper's size to 100k timesteps
//! with each setting the paper leaves unstated set as skrl users commonly set it, beside
//! Table III's 50k and 100k columns, and the pre-registered rule (written in the `sacv-*`
//! spec files before their runs) that picks the variant `paper-sac` uses.

use crate::base::error::Result;
use crate::experiment::doc::{Block, Csv};
use crate::experiment::learner_data::{learner_data, LearnerData};
use crate::experiment::profile::{run_dir, Profile, Role};
use crate::experiment::spec::Spec;
use crate::experiment::stats::wilson;
use std::path::Path;

/// The variants in the rule's order of preference (fewest departures from the paper first),
/// with the setting each changes.
pub const VARIANTS: [(&str, &str); 4] = [
    (
        "sacv-paper",
        "as the paper states it (lr 3e-2, linear mean, only the env clips)",
    ),
    ("sacv-lr3e-4", "learning_rate = 3e-4"),
    ("sacv-clip", "clip_actions = true"),
    ("sacv-tanh", "mean_tanh = true"),
];

/// Table III's waypoints at 50k and 100k timesteps, and the track's waypoints.
const PAPER_WAYPOINTS: [f64; 2] = [0.0, 2.0];
const TOTAL: f64 = 7.0;

/// One variant judged by the rule.
#[derive(Clone, Debug, PartialEq)]
pub struct Judged {
    /// Spec name.
    pub name: String,
    /// (a) mean `mean_return` over timesteps (90k, 100k] and over (40k, 50k].
    pub reward: [f64; 2],
    /// Evaluation waypoints at 50k and 100k.
    pub waypoints: [f64; 2],
    /// Evaluation finish rate at 50k and 100k.
    pub finish: [f64; 2],
    /// Whether (a), (b) and (c) hold.
    pub eligible: bool,
    /// `|wp(50k) − 0| / 7 + |wp(100k) − 2| / 7`.
    pub distance: f64,
}

fn window_mean(train: &Csv, lo: f64, hi: f64) -> f64 {
    let (t, r) = (train.col("timestep"), train.col("mean_return"));
    let v: Vec<f64> = t
        .iter()
        .zip(&r)
        .filter(|(&t, r)| t > lo && t <= hi && r.is_finite())
        .map(|(_, &r)| r)
        .collect();
    crate::experiment::stats::mean(&v)
}

/// Applies the rule to one variant's run folder (`dir` = `<runs>/<spec>/seed-<s>`).
pub fn judge(name: &str, d: &LearnerData, train: &Csv) -> Judged {
    let at = |metric: &str, k: f64| -> f64 {
        d.checkpoints
            .iter()
            .position(|&c| c == k)
            .and_then(|i| d.means(metric).get(i).copied())
            .unwrap_or(f64::NAN)
    };
    let waypoints = [
        at("avg_waypoints_passed", 50_000.0),
        at("avg_waypoints_passed", 100_000.0),
    ];
    let finish = [at("finish_rate", 50_000.0), at("finish_rate", 100_000.0)];
    let reward = [
        window_mean(train, 90_000.0, 100_000.0),
        window_mean(train, 40_000.0, 50_000.0),
    ];
    let eligible = reward[0] > reward[1]
        && waypoints.iter().all(|&w| w <= 3.0)
        && finish.iter().all(|&f| f == 0.0);
    let distance = (waypoints[0] - PAPER_WAYPOINTS[0]).abs() / TOTAL
        + (waypoints[1] - PAPER_WAYPOINTS[1]).abs() / TOTAL;
    Judged {
        name: name.into(),
        reward,
        waypoints,
        finish,
        eligible,
        distance,
    }
}

/// The rule's pick: the eligible variant with the smallest distance, ties to the earlier one;
/// `None` when none is eligible (then `paper-sac` keeps the paper's stated settings).
pub fn pick(judged: &[Judged]) -> Option<&Judged> {
    judged
        .iter()
        .filter(|j| j.eligible && j.distance.is_finite())
        .fold(None, |best: Option<&Judged>, j| match best {
            Some(b) if b.distance <= j.distance => Some(b),
            _ => Some(j),
        })
}

/// The section for a profile: from its own run folders when it runs the variants
/// (`sac_variants`), else, where the profile writes the paper's tables and the variants'
/// goldens are committed, from `<root>/golden`. Empty when there is nothing to show.
pub fn blocks(root: &Path, out: &Path, prof: &Profile) -> Result<Vec<Block>> {
    let own = prof.of(Role::SacVariant);
    let (dir, specs, seeds, source) = if !own.is_empty() {
        let specs: Vec<Spec> = own.into_iter().cloned().collect();
        (
            out.to_path_buf(),
            specs,
            prof.seeds.clone(),
            "this profile's runs",
        )
    } else {
        let golden = root.join("golden");
        if !prof.has_tables() || !golden.join(VARIANTS[0].0).is_dir() {
            return Ok(vec![]);
        }
        let mut specs = vec![];
        for (n, _) in VARIANTS {
            specs.push(Spec::load(
                &root.join("bench-spec").join(format!("{n}.toml")),
            )?);
        }
        let seeds = seeds_in(&golden.join(VARIANTS[0].0));
        if seeds.is_empty() {
            return Ok(vec![]);
        }
        (
            golden,
            specs,
            seeds,
            "the committed goldens of `reproduce --profile sac-variants`",
        )
    };
    let mut rows = vec![vec![
        "Table III (paper)".to_string(),
        "—".into(),
        "2.0k → 3.6k".into(),
        "0.0/7 → 2.0/7".into(),
        "0 → 0".into(),
        "—".into(),
        "—".into(),
    ]];
    let mut judged = vec![];
    for s in &specs {
        let d = learner_data(&dir, s, &seeds)?;
        let train = Csv::read(&run_dir(&dir, s, seeds[0]).join("train.csv"))?;
        let j = judge(&s.name, &d, &train);
        let finish: Vec<String> = [50_000.0, 100_000.0]
            .iter()
            .map(|&k| {
                let i = d.checkpoints.iter().position(|&c| c == k);
                match i.and_then(|i| d.pooled("finish_rate", [i])) {
                    Some((k, n)) => {
                        let (lo, hi) = wilson(k, n);
                        format!("{:.2} [{:.2}, {:.2}]", k as f64 / n as f64, lo, hi)
                    }
                    None => "—".into(),
                }
            })
            .collect();
        let setting = VARIANTS
            .iter()
            .find(|(n, _)| *n == s.name)
            .map(|(_, v)| *v)
            .unwrap_or("");
        rows.push(vec![
            format!("`{}`", s.name),
            setting.into(),
            format!("{:.1} → {:.1}", j.reward[1], j.reward[0]),
            format!("{:.2}/7 → {:.2}/7", j.waypoints[0], j.waypoints[1]),
            finish.join(" → "),
            if j.eligible {
                "yes".into()
            } else {
                "no".into()
            },
            format!("{:.3}", j.distance),
        ]);
        judged.push(j);
    }
    let verdict = match pick(&judged) {
        Some(j) => format!(
            "**Pick: `{}`** (eligible, D = {:.3}): `paper-sac` takes its setting.",
            j.name, j.distance
        ),
        None => "**Pick: none is eligible**: `paper-sac` keeps the paper's stated settings.".into(),
    };
    Ok(vec![
        Block::Heading(2, "SAC variants (paper size, to 100k timesteps)".into()),
        Block::Para(format!(
            "The paper's SAC at its size (4096 envs, batch 512), run to 100k timesteps with each setting the paper leaves unstated \
             set as skrl users commonly set it, beside Table III's 50k and 100k columns; from {source} (seed{} {}). \
             Reward: train.csv's mean `mean_return` over timesteps (40k, 50k] → (90k, 100k] (our reward scale, not the paper's). \
             Waypoints and finish rate (Wilson 95% interval over the evaluation episodes): evaluation at 50k → 100k. \
             The rule, written in the `sacv-*` spec files before the runs: a variant is eligible when its reward rises, its waypoints \
             stay ≤ 3/7 and it never finishes; of the eligible, the smallest D = |wp(50k) − 0|/7 + |wp(100k) − 2|/7 wins, ties to \
             the earlier row.",
            if seeds.len() == 1 { "" } else { "s" },
            seeds.iter().map(|s| s.to_string()).collect::<Vec<_>>().join(", ")
        )),
        Block::Table(
            ["Variant", "Setting", "Reward", "Waypoints", "Finish rate", "Eligible", "D"]
                .map(String::from)
                .to_vec(),
            rows,
        ),
        Block::Para(verdict),
    ])
}

/// The seeds of the `seed-<s>` folders under `dir`, ascending.
fn seeds_in(dir: &Path) -> Vec<u64> {
    let mut v: Vec<u64> = std::fs::read_dir(dir)
        .into_iter()
        .flatten()
        .filter_map(|e| {
            e.ok()?
                .file_name()
                .into_string()
                .ok()?
                .strip_prefix("seed-")?
                .parse()
                .ok()
        })
        .collect();
    v.sort_unstable();
    v
}

#[cfg(test)]
mod tests {
    use super::*;

    fn j(name: &str, eligible: bool, distance: f64) -> Judged {
        Judged {
            name: name.into(),
            reward: [1.0, 0.0],
            waypoints: [0.0, 0.0],
            finish: [0.0, 0.0],
            eligible,
            distance,
        }
    }

    #[test]
    fn pick_takes_the_closest_eligible_and_the_earlier_on_ties() {
        let v = [
            j("a", false, 0.0),
            j("b", true, 0.3),
            j("c", true, 0.2),
            j("d", true, 0.2),
        ];
        assert_eq!(pick(&v).unwrap().name, "c");
        assert!(pick(&[j("a", false, 0.0)]).is_none());
    }

    #[test]
    fn judge_applies_the_three_conditions() {
        let train =
            Csv::parse("timestep,mean_return\n45000,10\n50000,12\n95000,20\n100000,22\n").unwrap();
        let mut d = LearnerData {
            checkpoints: vec![50_000.0, 100_000.0],
            env_steps: vec![0.0, 0.0],
            metrics: Default::default(),
            eval_episodes: vec![vec![100.0], vec![100.0]],
        };
        d.metrics
            .insert("avg_waypoints_passed".into(), vec![vec![0.5], vec![1.5]]);
        d.metrics
            .insert("finish_rate".into(), vec![vec![0.0], vec![0.0]]);
        let r = judge("x", &d, &train);
        assert_eq!(r.reward, [21.0, 11.0]);
        assert!(r.eligible);
        assert!((r.distance - 1.0 / 7.0).abs() < 1e-12);
        d.metrics
            .insert("finish_rate".into(), vec![vec![0.0], vec![0.01]]);
        assert!(!judge("x", &d, &train).eligible);
        d.metrics
            .insert("finish_rate".into(), vec![vec![0.0], vec![0.0]]);
        d.metrics
            .insert("avg_waypoints_passed".into(), vec![vec![0.5], vec![3.5]]);
        assert!(!judge("x", &d, &train).eligible);
    }
}
