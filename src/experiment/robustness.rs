//! The robustness suite (`ductbench robustness`): one policy flown under named perturbations of
//! the model it was trained on, each on the same evaluation ducts, every rate with its Wilson
//! 95% interval.
//!
//! The suite is versioned ([`SUITE_VERSION`]): a perturbation is never changed under the same
//! version, so two `robustness.csv` files of one version are comparable. Each perturbation is
//! an edit of the spec the policy was trained on (relative to its values, so a scaled
//! airframe is scaled again); the spec hash of each row is of the edited spec.

use crate::base::error::Result;
use crate::experiment::doc::Block;
use crate::experiment::eval::{evaluate, Metrics, Policy};
use crate::experiment::spec::Spec;
use crate::flight::DuctFlight;
use crate::sim::duct::TurnAxis;

/// The suite's name and version, the first column of every row.
pub const SUITE_VERSION: &str = "robustness-v1";

/// Observation noise of the `obs-noise` perturbation, per observation block (p_rel, unit
/// direction to the waypoint, q, body velocity, body rates, last action), in observation units:
/// 0.01 is 3 cm of position and 3 cm/s of velocity (scaled by 1/3), 0.03 rad/s of body rate
/// (scaled by 1/π), about 1° of attitude; the last action is the policy's own and exact. Our
/// choice, of the order of a Crazyflie's onboard state estimate error in flight.
pub const OBS_NOISE_STD: [f64; 6] = [0.01, 0.01, 0.01, 0.01, 0.01, 0.0];

/// One named perturbation: what it changes, as an edit of the spec.
pub struct Perturbation {
    /// Short name (`robustness.csv`'s `perturbation` column).
    pub name: &'static str,
    /// What it does, for people.
    pub description: &'static str,
    /// The edit.
    pub apply: fn(&mut Spec),
}

/// The suite of [`SUITE_VERSION`], in its row order.
pub fn suite() -> Vec<Perturbation> {
    fn lag(s: &mut Spec, t: f64) {
        s.dynamics.motor_lag = true;
        s.dynamics.motor_time_constant_s = t;
    }
    vec![
        Perturbation {
            name: "nominal",
            description: "the spec as trained",
            apply: |_| {},
        },
        Perturbation {
            name: "mass+10%",
            description: "vehicle mass × 1.1 (hover rpm unchanged)",
            apply: |s| s.vehicle.mass_kg *= 1.1,
        },
        Perturbation {
            name: "mass-10%",
            description: "vehicle mass × 0.9",
            apply: |s| s.vehicle.mass_kg *= 0.9,
        },
        Perturbation {
            name: "kf+10%",
            description: "thrust coefficient kf × 1.1",
            apply: |s| s.vehicle.kf *= 1.1,
        },
        Perturbation {
            name: "kf-10%",
            description: "thrust coefficient kf × 0.9",
            apply: |s| s.vehicle.kf *= 0.9,
        },
        Perturbation {
            name: "motor-lag-20ms",
            description: "first-order motor lag, T = 20 ms",
            apply: |s| lag(s, 0.02),
        },
        Perturbation {
            name: "motor-lag-50ms",
            description: "first-order motor lag, T = 50 ms",
            apply: |s| lag(s, 0.05),
        },
        Perturbation {
            name: "drag",
            description: "linear drag (gym-pybullet-drones' formula)",
            apply: |s| s.dynamics.drag = true,
        },
        Perturbation {
            name: "wall-effect",
            description: "ground effect generalised to every duct wall",
            apply: |s| s.dynamics.wall_effect = true,
        },
        Perturbation {
            name: "obs-noise",
            description: "Gaussian observation noise, σ = 0.01 per block in observation units",
            apply: |s| s.perturb.observation_noise_std = OBS_NOISE_STD,
        },
        Perturbation {
            name: "latency-1",
            description: "one control step of action latency",
            apply: |s| s.perturb.action_latency_steps = 1,
        },
        Perturbation {
            name: "duct-3d",
            description: "3D ducts: each turn about a random axis ⟂ the current direction",
            apply: |s| s.duct.axis = TurnAxis::Random,
        },
    ]
}

/// The header of `robustness.csv`: `suite,perturbation`, then [`Metrics::header`].
pub fn header() -> String {
    format!("suite,perturbation,{}\n", Metrics::header())
}

/// One row of the suite's outcome: the perturbation's name, the metrics and the hash of the
/// perturbed spec.
pub struct SuiteRow {
    /// [`Perturbation::name`].
    pub name: &'static str,
    /// The evaluation's metrics.
    pub metrics: Metrics,
    /// The perturbed spec's hash.
    pub spec_hash: String,
}

/// Flies `policy` under every perturbation of the suite on `episodes` evaluation ducts of
/// `seed` (`spec`: the spec it was trained on, validated), `threads` perturbations at a time;
/// rows in suite order, the same for any `threads`.
pub fn fly_suite(
    spec: &Spec,
    policy: &dyn Policy,
    seed: u64,
    episodes: u32,
    threads: usize,
) -> Result<Vec<SuiteRow>> {
    let suite = suite();
    let mut specs = Vec::with_capacity(suite.len());
    for p in &suite {
        let mut s = spec.clone();
        s.eval.episodes = episodes;
        (p.apply)(&mut s);
        s.validate_at(std::path::Path::new(&format!(
            "{} (robustness perturbation {})",
            spec.name, p.name
        )))?;
        specs.push(s);
    }
    let metrics = crate::base::work::map_in_order(specs.len(), threads, |i| {
        evaluate(&DuctFlight::new(&specs[i].flight()), policy, seed).0
    });
    Ok(suite
        .iter()
        .zip(metrics)
        .zip(&specs)
        .map(|((p, metrics), s)| SuiteRow {
            name: p.name,
            metrics,
            spec_hash: s.hash(),
        })
        .collect())
}

/// `robustness.csv`'s text for [`fly_suite`]'s rows.
pub fn csv(rows: &[SuiteRow]) -> String {
    let mut text = header();
    for r in rows {
        text.push_str(&format!(
            "{SUITE_VERSION},{},{}\n",
            r.name,
            r.metrics.csv(&r.spec_hash)
        ));
    }
    text
}

/// [`fly_suite`] as `robustness.csv`'s text.
pub fn run_suite(
    spec: &Spec,
    policy: &dyn Policy,
    seed: u64,
    episodes: u32,
    threads: usize,
) -> Result<String> {
    Ok(csv(&fly_suite(spec, policy, seed, episodes, threads)?))
}

/// A rate with its Wilson 95% interval, in percent: `95% [93–97]`.
fn pct_cell(rate: f64, (lo, hi): (f64, f64)) -> String {
    format!("{:.0}% [{:.0}–{:.0}]", 100.0 * rate, 100.0 * lo, 100.0 * hi)
}

/// The report's table of [`fly_suite`]'s rows: one row per perturbation, finish, wall
/// collision, violation and timeout rates with their Wilson 95% intervals, mean waypoints and
/// return.
pub fn table(rows: &[SuiteRow], total: u32) -> Block {
    let header = [
        "Perturbation",
        "What",
        "Finish",
        "Wall collisions",
        "Violations",
        "Timeouts",
        "Waypoints",
        "Return",
    ]
    .map(String::from)
    .to_vec();
    let what: std::collections::BTreeMap<&str, &str> =
        suite().iter().map(|p| (p.name, p.description)).collect();
    let body = rows
        .iter()
        .map(|r| {
            let m = &r.metrics;
            let iv = m.intervals();
            vec![
                format!("`{}`", r.name),
                what.get(r.name).copied().unwrap_or("").to_string(),
                pct_cell(m.finish_rate, iv[0]),
                pct_cell(m.avg_collisions, iv[1]),
                pct_cell(m.avg_violations, iv[2]),
                pct_cell(m.timeout_rate, iv[3]),
                format!("{:.2}/{total}", m.avg_waypoints_passed),
                format!("{:.0}", m.avg_reward),
            ]
        })
        .collect();
    Block::Table(header, body)
}
