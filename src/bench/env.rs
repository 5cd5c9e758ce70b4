//! `ductbench bench env`: env steps per second of the batch env (random actions, no network)
//! at 1 and 2 threads, taken in turns so a slow phase of a shared machine falls on both, with
//! the mean episode length, one reset's cost and the batch's huge pages.

use crate::base::error::{Error, Result};
use crate::base::seed::{stream, Component};
use crate::env::batch::VecEnv;
use crate::env::Env;
use crate::experiment::spec::Spec;
use crate::flight::DuctFlight;
use serde::Serialize;
use std::path::Path;
use std::time::Instant;

/// One thread count's figures (env steps per second over the trials).
#[derive(Clone, Debug, Serialize)]
pub struct EnvCase {
    /// Threads.
    pub threads: usize,
    /// Median over the trials.
    pub env_steps_per_s: u64,
    /// Best trial.
    pub best_env_steps_per_s: u64,
    /// Worst trial.
    pub worst_env_steps_per_s: u64,
    /// ns per env step per thread at the (reported, whole) median, one decimal.
    pub ns_per_env_step_per_thread: f64,
    /// Every trial, in order.
    pub trials: Vec<u64>,
}

/// `bench env`'s report (its `--format json` object).
#[derive(Clone, Debug, Serialize)]
pub struct EnvReport {
    /// Where it ran.
    pub machine: super::machine::Machine,
    /// Envs in the batch.
    pub envs: usize,
    /// Batch steps per trial.
    pub steps: usize,
    /// Trials per thread count.
    pub repeat: usize,
    /// Mean episode length under random actions, steps (one decimal).
    pub mean_episode_steps: f64,
    /// One reset (a new duct) on one thread, ns.
    pub reset_ns: u64,
    /// (regions on huge pages, 2 MiB regions of the batch).
    pub huge_page_regions: [usize; 2],
    /// Per thread count: 1, then 2.
    pub cases: Vec<EnvCase>,
}

fn one_decimal(x: f64) -> f64 {
    (x * 10.0).round() / 10.0
}

/// Measures the batch env of `spec`: `n` envs (1..=65535), `repeat` trials (1..=100) of
/// `steps` batch steps (≥ 1) per thread count. Bad values exit 2 naming the flag.
pub fn measure(spec: &Spec, n: usize, steps: usize, repeat: usize) -> Result<EnvReport> {
    Ok(measure_all(std::slice::from_ref(spec), n, steps, repeat)?.remove(0))
}

/// [`measure`] of several specs in one run: every (spec, thread count) batch takes its trial in
/// turn, so a slow phase of a shared machine falls on all of them; one report per spec.
pub fn measure_all(
    specs: &[Spec],
    n: usize,
    steps: usize,
    repeat: usize,
) -> Result<Vec<EnvReport>> {
    if n == 0 || n >= 65536 {
        return Err(Error::Usage(format!("--envs {n}: allowed 1..=65535")));
    }
    if steps == 0 {
        return Err(Error::Usage("--steps 0: allowed 1 or more".into()));
    }
    if !(1..=100).contains(&repeat) {
        return Err(Error::Usage(format!("--repeat {repeat}: allowed 1..=100")));
    }
    let envs: Vec<DuctFlight> = specs.iter().map(|s| DuctFlight::new(&s.flight())).collect();
    let mut rng = stream(1, Component::RandomAction, 0, 0);
    let pool: Vec<f32> = (0..n * 4 * 16).map(|_| rng.range_f32(-1.0, 1.0)).collect();
    let actions = |k: usize| &pool[(k % 16) * n * 4..(k % 16 + 1) * n * 4];
    const THREADS: [usize; 2] = [1, 2];
    // (spec index, thread index, batch).
    let mut batches: Vec<(usize, usize, VecEnv<'_, DuctFlight>)> = Vec::new();
    for (e, env) in envs.iter().enumerate() {
        for (ti, &t) in THREADS.iter().enumerate() {
            let mut v = VecEnv::new(env, n, 1, t);
            for k in 0..20 {
                v.step(actions(k));
            }
            batches.push((e, ti, v));
        }
    }
    let huge: Vec<(usize, usize)> = (0..envs.len())
        .map(|e| batches[e * THREADS.len()].2.huge_pages())
        .collect();
    // trials[e][t][r]: env steps per second of trial r of spec e with THREADS[t] threads.
    let mut trials = vec![vec![Vec::with_capacity(repeat); THREADS.len()]; envs.len()];
    let mut ends = vec![0u64; envs.len()];
    let mut k = 20;
    for _ in 0..repeat {
        for (e, ti, v) in batches.iter_mut() {
            let t0 = Instant::now();
            for _ in 0..steps {
                v.step(actions(k));
                k += 1;
                ends[*e] += v
                    .steps()
                    .iter()
                    .filter(|s| s.terminated || s.truncated)
                    .count() as u64;
            }
            trials[*e][*ti].push((n * steps) as f64 / t0.elapsed().as_secs_f64());
        }
    }
    let mut reports = Vec::new();
    for (e, env) in envs.iter().enumerate() {
        let cases = THREADS
            .iter()
            .zip(&trials[e])
            .map(|(&t, x)| {
                let mut s = x.clone();
                s.sort_by(f64::total_cmp);
                let m = s.len();
                let med = if m % 2 == 1 {
                    s[m / 2]
                } else {
                    0.5 * (s[m / 2 - 1] + s[m / 2])
                };
                // The ns figure is of the median as reported (whole steps/s), so the two agree.
                let med = med.round();
                EnvCase {
                    threads: t,
                    env_steps_per_s: med as u64,
                    best_env_steps_per_s: s[m - 1].round() as u64,
                    worst_env_steps_per_s: s[0].round() as u64,
                    ns_per_env_step_per_thread: one_decimal(1e9 / med * t as f64),
                    trials: x.iter().map(|v| v.round() as u64).collect(),
                }
            })
            .collect();
        // Episodes end (and reset, drawing a new duct) this often; one reset's cost, timed
        // alone on fresh episode keys, says how much of a step that is.
        let episode_steps = (THREADS.len() * repeat * n * steps) as f64 / ends[e].max(1) as f64;
        let resets = 4096u32;
        let t0 = Instant::now();
        let mut sink = 0.0;
        for i in 0..resets {
            let key =
                crate::env::EpisodeKey::train(1, i % n as u32, 1_000_000 + (i / n as u32) as u64);
            sink += env.reset(&key).dynamics.p.x;
        }
        let reset_ns = t0.elapsed().as_secs_f64() * 1e9 / resets as f64;
        std::hint::black_box(sink);
        reports.push(EnvReport {
            machine: super::machine::this(),
            envs: n,
            steps,
            repeat,
            mean_episode_steps: one_decimal(episode_steps),
            reset_ns: reset_ns.round() as u64,
            huge_page_regions: [huge[e].0, huge[e].1],
            cases,
        });
    }
    Ok(reports)
}

/// `bench env --randomize`'s report (its `--format json` object): the spec as it is and with
/// `[randomize]` on, measured in turns.
#[derive(Clone, Debug, Serialize)]
pub struct RandomizeReport {
    /// The spec as given.
    pub nominal: EnvReport,
    /// The same spec with `[randomize] on = true`.
    pub randomized: EnvReport,
    /// Randomised / nominal median env steps per second, per thread count (1, then 2).
    pub ratio: Vec<f64>,
}

/// Runs `ductbench bench env` on the spec file `spec`: the report as a table, or as one JSON
/// object with `json`.
///
/// With `randomize`, the spec is measured as it is and with `[randomize]` on (its ranges as the
/// spec gives them, else the defaults), in turns, and the ratio printed.
pub fn run_bench(
    spec: &Path,
    n: usize,
    steps: usize,
    repeat: usize,
    json: bool,
    randomize: bool,
) -> Result<()> {
    let spec = Spec::load(spec)?;
    if randomize {
        return run_randomize(&spec, n, steps, repeat, json);
    }
    let r = measure(&spec, n, steps, repeat)?;
    if json {
        println!(
            "{}",
            serde_json::to_string(&r).expect("a report serialises")
        );
        return Ok(());
    }
    println!(
        "batch env, {n} envs, random actions, {repeat} trials of {steps} batch steps per \
         thread count (in turns), spec {}",
        spec.name
    );
    println!(
        "{:>8} {:>14} {:>14} {:>14} {:>20}",
        "threads", "median /s", "best /s", "worst /s", "ns/env step/thread"
    );
    for c in &r.cases {
        println!(
            "{:>8} {:>14} {:>14} {:>14} {:>20.1}",
            c.threads,
            c.env_steps_per_s,
            c.best_env_steps_per_s,
            c.worst_env_steps_per_s,
            c.ns_per_env_step_per_thread
        );
    }
    println!("(env steps per second)");
    println!(
        "2-thread / 1-thread (medians): {:.2}x",
        r.cases[1].env_steps_per_s as f64 / r.cases[0].env_steps_per_s as f64
    );
    println!(
        "episodes last {:.1} steps on average; each reset (a new duct) costs {} ns on one \
         thread, ≈{:.0} ns per env step",
        r.mean_episode_steps,
        r.reset_ns,
        r.reset_ns as f64 / r.mean_episode_steps
    );
    let [on, all] = r.huge_page_regions;
    if all > 0 {
        println!(
            "huge pages: the kernel moved {on} of the batch's {all} 2 MiB regions onto them{}",
            if on * 2 < all {
                " (fewer than half: steps may run ≈1.1-1.2x slower)"
            } else {
                ""
            }
        );
    }
    Ok(())
}

fn run_randomize(spec: &Spec, n: usize, steps: usize, repeat: usize, json: bool) -> Result<()> {
    let mut nominal = spec.clone();
    nominal.randomize.on = false;
    let mut dr = spec.clone();
    dr.randomize.on = true;
    let mut r = measure_all(&[nominal, dr], n, steps, repeat)?;
    let randomized = r.remove(1);
    let nominal = r.remove(0);
    let ratio: Vec<f64> = nominal
        .cases
        .iter()
        .zip(&randomized.cases)
        .map(|(a, b)| {
            (b.env_steps_per_s as f64 / a.env_steps_per_s as f64 * 1000.0).round() / 1000.0
        })
        .collect();
    let rep = RandomizeReport {
        nominal,
        randomized,
        ratio,
    };
    if json {
        println!(
            "{}",
            serde_json::to_string(&rep).expect("a report serialises")
        );
        return Ok(());
    }
    println!(
        "batch env, {n} envs, random actions, {repeat} trials of {steps} batch steps per \
         (randomisation, thread count), in turns; spec {}",
        spec.name
    );
    println!(
        "{:>12} {:>8} {:>14} {:>14} {:>20} {:>10}",
        "randomize", "threads", "median /s", "best /s", "ns/env step/thread", "reset ns"
    );
    for (label, r) in [("off", &rep.nominal), ("on", &rep.randomized)] {
        for c in &r.cases {
            println!(
                "{:>12} {:>8} {:>14} {:>14} {:>20.1} {:>10}",
                label,
                c.threads,
                c.env_steps_per_s,
                c.best_env_steps_per_s,
                c.ns_per_env_step_per_thread,
                r.reset_ns
            );
        }
    }
    for (c, x) in rep.nominal.cases.iter().zip(&rep.ratio) {
        println!(
            "randomize on / off, {} thread{} (medians): {x:.3}x",
            c.threads,
            if c.threads == 1 { "" } else { "s" }
        );
    }
    Ok(())
}
