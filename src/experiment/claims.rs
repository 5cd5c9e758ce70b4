//! The paper's claims judged on our data: a three-way [`Verdict`] per claim from a rule with
//! tolerances fixed here (before any run is read), the claims table of the report, and the
//! training budget of each learner beside the paper's.

use crate::experiment::doc::Block;
use crate::experiment::learner_data::LearnerData;
use crate::experiment::spec::{Algo, Spec};
use crate::experiment::stats::wilson;

/// The verdict on one claim.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Verdict {
    /// The data supports the claim within its tolerance.
    Supported,
    /// The data contradicts the claim beyond its tolerance.
    NotSupported,
    /// The data cannot tell (the interval straddles the tolerance, or no data).
    Inconclusive,
}

impl Verdict {
    /// `supported`, `not supported` or `inconclusive`.
    pub fn as_str(self) -> &'static str {
        match self {
            Verdict::Supported => "supported",
            Verdict::NotSupported => "not supported",
            Verdict::Inconclusive => "inconclusive",
        }
    }

    /// A claim made of `parts`: supported when every part is, not supported when any part is
    /// not, else (and for no parts) inconclusive.
    pub fn all(parts: &[Verdict]) -> Verdict {
        if parts.contains(&Verdict::NotSupported) {
            Verdict::NotSupported
        } else if !parts.is_empty() && parts.iter().all(|&p| p == Verdict::Supported) {
            Verdict::Supported
        } else {
            Verdict::Inconclusive
        }
    }
}

impl std::fmt::Display for Verdict {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// "The rate is at least `threshold`", judged on `k` successes of `n` episodes by their Wilson
/// 95% interval: supported when its lower bound is ≥ `threshold`, not supported when its upper
/// bound is < `threshold`, else inconclusive.
pub fn judge_at_least(k: u64, n: u64, threshold: f64) -> Verdict {
    let (lo, hi) = wilson(k, n);
    if lo >= threshold {
        Verdict::Supported
    } else if hi < threshold {
        Verdict::NotSupported
    } else {
        Verdict::Inconclusive
    }
}

/// "The rate is at most `threshold`", judged on `k` of `n` by their Wilson 95% interval:
/// supported when its upper bound is ≤ `threshold`, not supported when its lower bound is
/// > `threshold`, else inconclusive.
pub fn judge_at_most(k: u64, n: u64, threshold: f64) -> Verdict {
    let (lo, hi) = wilson(k, n);
    if hi <= threshold {
        Verdict::Supported
    } else if lo > threshold {
        Verdict::NotSupported
    } else {
        Verdict::Inconclusive
    }
}

/// Claim 1: the finish rate (fraction of episodes) that "completes the course" is held to,
/// from the 6th checkpoint on.
pub const C1_FINISH_MIN: f64 = 0.98;
/// Claim 1: the wall-collision rate (fraction of episodes) that "no collisions" allows.
pub const C1_COLLISION_MAX: f64 = 0.02;
/// Claim 2: the finish rate (= rate of episodes passing every waypoint) at the last two
/// checkpoints that "passes all 7/7 waypoints" is held to.
pub const C2_FINISH_MIN: f64 = 0.95;
/// Claim 3: the paper's average deviation, m.
pub const C3_DEVIATION_M: f64 = 0.064;
/// Claim 3: the tolerance around [`C3_DEVIATION_M`], m.
pub const C3_DEVIATION_TOL_M: f64 = 0.03;
/// Claim 3: the mean finish rate a checkpoint needs for its deviation to count.
pub const C3_FINISH_MIN: f64 = 0.9;
/// Claim 4: the finish rate that "never finishes" allows.
pub const C4_FINISH_MAX: f64 = 0.02;
/// Claim 4: the wall-collision rate that "collides every episode" is held to.
pub const C4_COLLISION_MIN: f64 = 0.98;
/// Claim 5: the most mean waypoints passed (of 7) at any checkpoint.
pub const C5_WAYPOINTS_MAX: f64 = 3.0;

/// The general rule, printed above the claims table.
pub const RULE_PARAGRAPH: &str = "Each claim is judged by the rule in its row; the tolerances were fixed before the runs were looked at. \
A claim about a rate pools the evaluation episodes of the checkpoints it speaks of over all seeds (k of n episodes) and takes the \
Wilson 95% interval of the pooled rate: **supported** when the whole interval lies within the tolerance, **not supported** when the \
whole interval lies beyond it, **inconclusive** when the interval straddles it (too few episodes to tell) or the CSVs predate the \
episode counts (\"no interval data\"). Pooling treats the episodes as independent draws and ignores the spread between seeds. A claim \
with several parts is supported when every part is, not supported when any part is not, else inconclusive. The deviation and \
waypoint claims are point rules on the mean over seeds: the CSVs carry no per-episode spread for them.";

/// A verdict on one paper claim.
#[derive(Clone, Debug, PartialEq)]
pub struct Claim {
    /// The claim as the paper makes it.
    pub claim: String,
    /// What our data says of it.
    pub verdict: Verdict,
    /// The tolerance and the rule it is judged by.
    pub rule: String,
    /// What our data shows.
    pub evidence: String,
    /// The training budget behind it, as a fraction of the paper's ([`budget`]).
    pub budget: String,
}

/// PPO's budget in the paper: 4096 envs × 256 steps × 500 updates (paper §III-C, Table II).
pub const PAPER_PPO_ENV_STEPS: u64 = 4096 * 256 * 500;
/// SAC's budget in the paper: 650k timesteps (vector env steps; paper §III-C, Table III).
pub const PAPER_SAC_TIMESTEPS: u64 = 650_000;

/// A learner spec's training budget beside the paper's, e.g. `8.2 M of the paper's 524.3 M env
/// steps (1.6%)` (PPO) or `12,000 of the paper's 650,000 timesteps (1.8%), 64 envs` (SAC).
pub fn budget(spec: &Spec) -> String {
    let pct = |a: u64, b: u64| 100.0 * a as f64 / b as f64;
    match spec.algo {
        Algo::Ppo => {
            let p = &spec.ppo;
            let n = p.num_envs as u64 * p.rollout_steps as u64 * p.updates as u64;
            format!(
                "{:.1} M of the paper's {:.1} M env steps ({:.1}%)",
                n as f64 / 1e6,
                PAPER_PPO_ENV_STEPS as f64 / 1e6,
                pct(n, PAPER_PPO_ENV_STEPS)
            )
        }
        Algo::Sac => format!(
            "{} of the paper's {} timesteps ({:.1}%), {} envs",
            thousands(spec.sac.timesteps),
            thousands(PAPER_SAC_TIMESTEPS),
            pct(spec.sac.timesteps, PAPER_SAC_TIMESTEPS),
            spec.sac.num_envs
        ),
        Algo::Scripted => "no training".into(),
    }
}

/// `12345678` as `12,345,678`.
fn thousands(n: u64) -> String {
    let d = n.to_string();
    let mut out = String::new();
    for (i, c) in d.chars().enumerate() {
        if i > 0 && (d.len() - i).is_multiple_of(3) {
            out.push(',');
        }
        out.push(c);
    }
    out
}

/// A fraction as a percentage without trailing zeros: 0.98 → `98%`.
fn pct(x: f64) -> String {
    format!("{}%", (1e6 * x).round() / 1e4)
}

/// `what k/n (rate%, Wilson 95% lo–hi%)`, one decimal.
fn pooled_text(what: &str, (k, n): (u64, u64)) -> String {
    let (lo, hi) = wilson(k, n);
    format!(
        "{what} {k}/{n} ({:.1}%, 95% CI {:.1}–{:.1}%)",
        100.0 * k as f64 / n as f64,
        100.0 * lo,
        100.0 * hi
    )
}

/// One part of a rate claim: what is counted, its pooled episodes (k, n) (None without interval
/// data), and the judge of (k, n).
type Part<'a> = (&'a str, Option<(u64, u64)>, &'a dyn Fn(u64, u64) -> Verdict);

/// Judges a rate claim made of `parts` ([`Verdict::all`]), with evidence `what k/n (…) → verdict`
/// per part, or inconclusive with evidence starting "no interval data" where any part has none;
/// then the point figures `point` after "; ".
fn judge_parts(parts: &[Part], point: String) -> (Verdict, String) {
    let pooled: Option<Vec<(u64, u64)>> = parts.iter().map(|p| p.1).collect();
    let Some(pooled) = pooled else {
        let s = "no interval data (CSVs without `eval_episodes`)";
        return (Verdict::Inconclusive, format!("{s}; {point}"));
    };
    let verdicts: Vec<Verdict> = parts
        .iter()
        .zip(&pooled)
        .map(|(p, &(k, n))| p.2(k, n))
        .collect();
    let text = parts
        .iter()
        .zip(&pooled)
        .zip(&verdicts)
        .map(|((p, &c), v)| format!("{} → {v}", pooled_text(p.0, c)))
        .collect::<Vec<_>>()
        .join(", ");
    (Verdict::all(&verdicts), format!("{text}; {point}"))
}

/// The paper's claims, judged on our data (PPO and SAC learner data) by the rules above, each
/// with its learner's budget (`ppo_budget`, `sac_budget`: [`budget`]).
pub fn claims(
    ppo: &LearnerData,
    sac: &LearnerData,
    ppo_budget: &str,
    sac_budget: &str,
) -> Vec<Claim> {
    vec![
        ppo_clean_course(ppo, ppo_budget),
        ppo_all_waypoints(ppo, ppo_budget),
        ppo_deviation(ppo, ppo_budget),
        sac_never_finishes(sac, sac_budget),
        sac_few_waypoints(sac, sac_budget),
    ]
}

/// The index of the 6th of 8 checkpoints (paper: 300 updates) among `n`, scaled.
fn sixth_of_eight(n: usize) -> usize {
    (n * 6).div_ceil(8).saturating_sub(1)
}

/// `v[k]`, NaN past the end.
fn at(v: &[f64], k: usize) -> f64 {
    v.get(k).copied().unwrap_or(f64::NAN)
}

/// Claim 1: PPO finishes without collisions from the 6th of 8 checkpoints on.
fn ppo_clean_course(ppo: &LearnerData, budget: &str) -> Claim {
    let n = ppo.checkpoints.len();
    let fin = ppo.means("finish_rate");
    let col = ppo.means("avg_collisions");
    let pos = sixth_of_eight(n);
    let clean: Vec<bool> = (0..n)
        .map(|k| at(&fin, k) >= 1.0 && at(&col, k) <= 0.0)
        .collect();
    let first_clean_from = (0..n).find(|&k| clean[k..].iter().all(|&c| c));
    let point = match first_clean_from {
        Some(k) => format!(
            "mean finish rate 100% and 0 collisions from checkpoint {} (column {} of {n}) on",
            ppo.checkpoints[k],
            k + 1
        ),
        None => format!(
            "final checkpoint: mean finish rate {:.0}%, collisions {:.2}",
            100.0 * fin.last().copied().unwrap_or(f64::NAN),
            col.last().copied().unwrap_or(f64::NAN)
        ),
    };
    let (verdict, evidence) = judge_parts(
        &[
            ("finished", ppo.pooled("finish_rate", pos..n), &|k, n| {
                judge_at_least(k, n, C1_FINISH_MIN)
            }),
            (
                "wall collisions",
                ppo.pooled("avg_collisions", pos..n),
                &|k, n| judge_at_most(k, n, C1_COLLISION_MAX),
            ),
        ],
        point,
    );
    Claim {
        budget: budget.to_string(),
        claim: "PPO completes the course with no collisions by checkpoint 300 (6th of 8) and from then on".into(),
        verdict,
        rule: format!(
            "Episodes pooled over the 6th to last checkpoints and all seeds, Wilson 95%. Finish: supported if the lower bound ≥ {f}, \
             not supported if the upper bound < {f}. Wall collisions: supported if the upper bound ≤ {c}, not supported if the lower \
             bound > {c}. Both supported: supported; either not supported: not supported; else inconclusive.",
            f = pct(C1_FINISH_MIN),
            c = pct(C1_COLLISION_MAX)
        ),
        evidence,
    }
}

/// Claim 2: PPO passes every waypoint at the last two checkpoints (passing every waypoint is
/// finishing).
fn ppo_all_waypoints(ppo: &LearnerData, budget: &str) -> Claim {
    let n = ppo.checkpoints.len();
    let wp = ppo.means("avg_waypoints_passed");
    let last2 = n.saturating_sub(2)..n;
    let (verdict, evidence) = judge_parts(
        &[(
            "finished",
            ppo.pooled("finish_rate", last2.clone()),
            &|k, n| judge_at_least(k, n, C2_FINISH_MIN),
        )],
        format!(
            "mean waypoints at the last two checkpoints: {}",
            wp.get(last2)
                .unwrap_or_default()
                .iter()
                .map(|w| format!("{w:.2}"))
                .collect::<Vec<_>>()
                .join(", ")
        ),
    );
    Claim {
        budget: budget.to_string(),
        claim: "PPO passes all 7/7 waypoints at the final checkpoints".into(),
        verdict,
        rule: format!(
            "An episode passes all waypoints exactly when it finishes: finish rate pooled over the last two checkpoints and all \
             seeds, Wilson 95%. Supported if the lower bound ≥ {f}, not supported if the upper bound < {f}, else inconclusive.",
            f = pct(C2_FINISH_MIN)
        ),
        evidence,
    }
}

/// Claim 3: the deviation of a policy that flies the course: only checkpoints from the 6th
/// on where PPO finishes at least 90% of the evaluation ducts count.
fn ppo_deviation(ppo: &LearnerData, budget: &str) -> Claim {
    let n = ppo.checkpoints.len();
    let fin = ppo.means("finish_rate");
    let pos = sixth_of_eight(n);
    let dev = ppo.means("avg_deviation_m");
    let late_min = (pos.min(n.saturating_sub(1))..n)
        .filter(|&k| at(&fin, k) >= C3_FINISH_MIN)
        .map(|k| at(&dev, k))
        .fold(f64::INFINITY, f64::min);
    Claim {
        budget: budget.to_string(),
        claim: format!(
            "PPO's average deviation falls to about 0.06 m on completed courses (paper 0.063–0.064 m; we accept {:.3}–{:.3} m)",
            C3_DEVIATION_M - C3_DEVIATION_TOL_M,
            C3_DEVIATION_M + C3_DEVIATION_TOL_M
        ),
        verdict: if !late_min.is_finite() {
            Verdict::Inconclusive
        } else if (late_min - C3_DEVIATION_M).abs() <= C3_DEVIATION_TOL_M {
            Verdict::Supported
        } else {
            Verdict::NotSupported
        },
        rule: format!(
            "Point estimate (the CSVs carry no per-episode spread of the deviation): the lowest mean average deviation over the \
             checkpoints from the 6th on where the mean finish rate ≥ {}. Supported if within {C3_DEVIATION_M} ± {C3_DEVIATION_TOL_M} m, \
             else not supported; inconclusive if no checkpoint qualifies.",
            pct(C3_FINISH_MIN)
        ),
        evidence: if late_min.is_finite() {
            format!("lowest mean average deviation from the 6th checkpoint on, where PPO finishes ≥ 90%: {late_min:.3} m")
        } else {
            "no checkpoint from the 6th on where PPO finishes ≥ 90% of the ducts".to_string()
        },
    }
}

/// Claim 4: SAC never finishes and collides every episode, over every SAC checkpoint.
fn sac_never_finishes(sac: &LearnerData, budget: &str) -> Claim {
    let ns = sac.checkpoints.len();
    let sfin = sac.means("finish_rate");
    let scol = sac.means("avg_collisions");
    let point = format!(
        "max mean finish rate {:.0}%, min collisions/episode {:.2}{}",
        100.0 * sfin.iter().copied().fold(0.0, f64::max),
        scol.iter().copied().fold(f64::INFINITY, f64::min),
        match sac.means("avg_violations") {
            v if v.is_empty() => String::new(),
            v => format!(
                ", min violations/episode {:.2}",
                v.iter().copied().fold(f64::INFINITY, f64::min)
            ),
        }
    );
    let (verdict, evidence) = judge_parts(
        &[
            ("finished", sac.pooled("finish_rate", 0..ns), &|k, n| {
                judge_at_most(k, n, C4_FINISH_MAX)
            }),
            (
                "wall collisions",
                sac.pooled("avg_collisions", 0..ns),
                &|k, n| judge_at_least(k, n, C4_COLLISION_MIN),
            ),
        ],
        point,
    );
    Claim {
        budget: budget.to_string(),
        claim: "SAC (paper settings) never finishes and collides every episode".into(),
        verdict,
        rule: format!(
            "Episodes pooled over all checkpoints and seeds, Wilson 95%. Never finishes: supported if the finish upper bound ≤ {f}, \
             not supported if its lower bound > {f}. Collides: supported if the wall-collision lower bound ≥ {c}, not supported if \
             its upper bound < {c}. Both supported: supported; either not supported: not supported; else inconclusive.",
            f = pct(C4_FINISH_MAX),
            c = pct(C4_COLLISION_MIN)
        ),
        evidence,
    }
}

/// Claim 5: SAC passes at most 3 of 7 waypoints at any checkpoint.
fn sac_few_waypoints(sac: &LearnerData, budget: &str) -> Claim {
    let swp = sac.means("avg_waypoints_passed");
    let max_wp = swp.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    Claim {
        budget: budget.to_string(),
        claim: "SAC passes at most 3 of 7 waypoints".into(),
        verdict: if !max_wp.is_finite() {
            Verdict::Inconclusive
        } else if max_wp <= C5_WAYPOINTS_MAX + 1e-9 {
            Verdict::Supported
        } else {
            Verdict::NotSupported
        },
        rule: format!(
            "Point estimate (the CSVs carry no per-episode spread of the waypoints): supported if the largest mean waypoints \
             passed over the checkpoints ≤ {C5_WAYPOINTS_MAX}, else not supported."
        ),
        evidence: format!("max mean waypoints passed: {max_wp:.2}"),
    }
}

/// The report's claims section: heading, [`RULE_PARAGRAPH`] and the table (claim, verdict in
/// bold, tolerance / rule, evidence, budget) of [`claims`].
pub fn section(
    ppo: &LearnerData,
    sac: &LearnerData,
    ppo_budget: &str,
    sac_budget: &str,
) -> Vec<Block> {
    let header = [
        "Claim",
        "Our runs",
        "Tolerance / rule",
        "Evidence",
        "Budget (of the paper's)",
    ];
    vec![
        Block::Heading(2, "The paper's claims, checked against our data".into()),
        Block::Para(RULE_PARAGRAPH.into()),
        Block::Table(
            header.iter().map(|s| s.to_string()).collect(),
            claims(ppo, sac, ppo_budget, sac_budget)
                .into_iter()
                .map(|c| {
                    vec![
                        c.claim,
                        format!("**{}**", c.verdict),
                        c.rule,
                        c.evidence,
                        c.budget,
                    ]
                })
                .collect(),
        ),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::BTreeMap;
    use std::path::Path;

    #[test]
    fn budgets_are_stated_as_fractions_of_the_papers() {
        let load = |n: &str| Spec::load(Path::new(&format!("bench-spec/{n}.toml"))).unwrap();
        assert_eq!(
            budget(&load("quick-ppo")),
            "8.2 M of the paper's 524.3 M env steps (1.6%)"
        );
        assert_eq!(
            budget(&load("paper-ppo")),
            "524.3 M of the paper's 524.3 M env steps (100.0%)"
        );
        assert_eq!(
            budget(&load("quick-sac")),
            "12,000 of the paper's 650,000 timesteps (1.8%), 64 envs"
        );
        assert_eq!(thousands(1_000_000), "1,000,000");
        assert_eq!(thousands(999), "999");
    }

    #[test]
    fn rate_judges_follow_the_wilson_bounds() {
        // 600 of 600: lo = 600 / (600 + z²) = 0.9936 ≥ 0.98.
        assert!((wilson(600, 600).0 - 0.99364).abs() < 1e-5);
        assert_eq!(judge_at_least(600, 600, 0.98), Verdict::Supported);
        // 570 of 600: hi = 0.9648 < 0.98.
        assert!((wilson(570, 600).1 - 0.9648).abs() < 1e-4);
        assert_eq!(judge_at_least(570, 600, 0.98), Verdict::NotSupported);
        // 20 of 20: lo = 0.839, hi = 1: straddles 0.98.
        assert!((wilson(20, 20).0 - 0.8389).abs() < 1e-4);
        assert_eq!(judge_at_least(20, 20, 0.98), Verdict::Inconclusive);
        // At most 2%: 0 of 600 (hi 0.0064) supported; 30 of 600 (lo 0.035) not; 0 of 20 (hi 0.161) inconclusive.
        assert_eq!(judge_at_most(0, 600, 0.02), Verdict::Supported);
        assert_eq!(judge_at_most(30, 600, 0.02), Verdict::NotSupported);
        assert_eq!(judge_at_most(0, 20, 0.02), Verdict::Inconclusive);
        use Verdict::*;
        assert_eq!(Verdict::all(&[Supported, Supported]), Supported);
        assert_eq!(Verdict::all(&[Supported, Inconclusive]), Inconclusive);
        assert_eq!(Verdict::all(&[Inconclusive, NotSupported]), NotSupported);
        assert_eq!(Verdict::all(&[]), Inconclusive);
        assert_eq!(
            [Supported, NotSupported, Inconclusive].map(Verdict::as_str),
            ["supported", "not supported", "inconclusive"]
        );
        assert_eq!(pct(0.98), "98%");
        assert_eq!(pct(0.02), "2%");
    }

    /// 8 checkpoints, 2 seeds of 100 episodes (`episodes` NaN: an old CSV); each metric the
    /// same value at every checkpoint and seed, except `finish_rate`, per checkpoint.
    fn data(finish: [f64; 8], metrics: &[(&str, f64)], episodes: f64) -> LearnerData {
        let mut m: BTreeMap<String, Vec<Vec<f64>>> = metrics
            .iter()
            .map(|&(k, v)| (k.to_string(), vec![vec![v; 2]; 8]))
            .collect();
        m.insert(
            "finish_rate".into(),
            finish.iter().map(|&f| vec![f; 2]).collect(),
        );
        LearnerData {
            checkpoints: (1..=8).map(|k| 50.0 * k as f64).collect(),
            env_steps: vec![0.0; 8],
            metrics: m,
            eval_episodes: vec![vec![episodes; 2]; 8],
        }
    }

    #[test]
    fn claims_get_three_way_verdicts_from_pooled_episodes() {
        let ppo_ok = data(
            [0.0, 0.2, 0.5, 0.8, 0.9, 1.0, 1.0, 1.0],
            &[
                ("avg_collisions", 0.0),
                ("avg_waypoints_passed", 7.0),
                ("avg_deviation_m", 0.07),
            ],
            100.0,
        );
        let sac = data(
            [0.0; 8],
            &[
                ("avg_collisions", 1.0),
                ("avg_violations", 0.0),
                ("avg_waypoints_passed", 1.5),
            ],
            100.0,
        );
        let c = claims(&ppo_ok, &sac, "b1", "b2");
        let v: Vec<&str> = c.iter().map(|c| c.verdict.as_str()).collect();
        // C1: 600/600 finished (lo 0.9936), 0/600 collisions (hi 0.0064); C2: 400/400 (lo 0.9905).
        assert_eq!(v, ["supported"; 5]);
        assert_eq!(
            c[0].evidence,
            "finished 600/600 (100.0%, 95% CI 99.4–100.0%) → supported, wall collisions 0/600 (0.0%, 95% CI 0.0–0.6%) → supported; \
             mean finish rate 100% and 0 collisions from checkpoint 300 (column 6 of 8) on"
        );
        assert!(c[1]
            .evidence
            .ends_with("mean waypoints at the last two checkpoints: 7.00, 7.00"));
        assert!(c[3].evidence.starts_with(
            "finished 0/1600 (0.0%, 95% CI 0.0–0.2%) → supported, wall collisions 1600/1600"
        ));
        assert!(
            c[3].evidence.ends_with("min violations/episode 0.00"),
            "{}",
            c[3].evidence
        );
        assert!(c[0].rule.contains("lower bound ≥ 98%") && c[0].rule.contains("upper bound ≤ 2%"));
        assert!(c[2].rule.starts_with("Point estimate"));

        // 95% finished from the 6th on: 570/600, hi 0.9648 < 0.98 → not supported; C2 380/400
        // [0.923, 0.967] straddles 0.95 → inconclusive; deviation 0.2 m → not supported.
        let mut ppo = ppo_ok.clone();
        ppo.metrics
            .insert("finish_rate".into(), vec![vec![0.95; 2]; 8]);
        ppo.metrics
            .insert("avg_deviation_m".into(), vec![vec![0.2; 2]; 8]);
        let c = claims(&ppo, &sac, "", "");
        let v: Vec<&str> = c.iter().map(|c| c.verdict.as_str()).collect();
        assert_eq!(v[..3], ["not supported", "inconclusive", "not supported"]);

        // 5 episodes a seed: 30/30 finished (lo 0.886) cannot show ≥ 98% → inconclusive.
        let mut few = ppo_ok.clone();
        few.eval_episodes = vec![vec![5.0; 2]; 8];
        assert_eq!(claims(&few, &sac, "", "")[0].verdict, Verdict::Inconclusive);

        // Old CSVs: no interval data → the rate claims are inconclusive, the point rules stand.
        let old = |d: &LearnerData| LearnerData {
            eval_episodes: vec![vec![f64::NAN; 2]; 8],
            ..d.clone()
        };
        let c = claims(&old(&ppo_ok), &old(&sac), "", "");
        let v: Vec<&str> = c.iter().map(|c| c.verdict.as_str()).collect();
        assert_eq!(
            v,
            [
                "inconclusive",
                "inconclusive",
                "supported",
                "inconclusive",
                "supported"
            ]
        );
        assert!(c[0].evidence.starts_with("no interval data"));
        // No qualifying checkpoint: the deviation claim is inconclusive.
        let never = data([0.0; 8], &[("avg_collisions", 1.0)], 100.0);
        let c = claims(&never, &sac, "", "");
        assert_eq!(c[2].verdict, Verdict::Inconclusive);
        assert_eq!(c[0].verdict, Verdict::NotSupported);

        let Block::Table(h, rows) = &section(&ppo_ok, &sac, "b1", "b2")[2] else {
            panic!("not a table")
        };
        assert_eq!(h[2], "Tolerance / rule");
        assert_eq!(rows[0][1], "**supported**");
        assert_eq!(rows[4][4], "b2");
    }
}
