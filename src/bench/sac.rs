//! `ductbench bench sac`: SAC gradient steps per second at batch 512 with the paper's networks
//! (actor 20 → 256 → 128 → 4, twin critics 24 → 256 → 128 → 1 and their targets), replay
//! sampling included, on 1 and 2 threads, beside skrl on the same CPU; and whole timesteps of
//! the paper's SAC run (acting on 4096 envs, the env step, the replay write and one gradient
//! step) beside their FLOP floor at the FMA peak measured in the same run.
//!
//! The gradient-step replay buffer holds 1e6 transitions of random data (full, as in the
//! paper's run after its first 1e6 transitions); each timed step is
//! [`SacLearner::gradient_step`]. The timesteps run a SAC spec (`--spec`, default
//! `bench-spec/paper-sac.toml`) with learning
//! from the first timestep (no random phase) after a warm-up, with the replay full (the state
//! of all but the first 244 of the paper run's 650k timesteps).

use crate::base::error::Result;
use crate::base::seed::{stream, Component};
use crate::env::batch::VecEnv;
use crate::experiment::spec::Spec;
use crate::flight::DuctFlight;
use crate::learn::sac::{ReplayBuffer, SacConfig, SacLearner};
use serde::Serialize;
use std::path::Path;
use std::time::Instant;

/// skrl 2.1.1 SAC (torch 2.15.0, MKL, this project's 2-core CPU), batch 512, buffer 1e6,
/// twin critics, gradient steps per second with **sampling with replacement** (what this
/// crate does), for 1 and 2 torch threads. Measured with skrl's own SAC agent, table
/// "skrl SAC, batch 512, replay buffer 1e6, twin critics": `| 1 | 33.7 | 69.7 | 32.5 … |` and
/// `| 2 | 43.2 | 99.1 | 44.4 … |` (column "sampling with replacement").
pub const SKRL_GRAD_STEPS_PER_S: [(usize, f64); 2] = [(1, 69.7), (2, 99.1)];

/// The same table's column "skrl's default sampling" (`torch.randperm`-based), 1 and 2 threads.
pub const SKRL_DEFAULT_SAMPLING_GRAD_STEPS_PER_S: [(usize, f64); 2] = [(1, 33.7), (2, 43.2)];

/// One measured case.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Case {
    /// Threads.
    pub threads: usize,
    /// Batch size.
    pub batch: usize,
    /// Gradient steps per second (best of the repetitions).
    pub grad_steps_per_s: f64,
    /// skrl's figure (sampling with replacement) on this CPU.
    pub skrl_grad_steps_per_s: f64,
    /// `grad_steps_per_s / skrl_grad_steps_per_s`.
    pub ratio: f64,
}

/// Measures the cases (`quick`: fewer steps, noisier).
pub fn measure(quick: bool) -> Vec<Case> {
    let cfg = SacConfig::default();
    let (od, ad) = (20, 4);
    let n = 1000;
    let rows = cfg.buffer_size as usize / n;
    let mut replay = ReplayBuffer::new(rows, n, od, ad);
    let mut s = stream(0, Component::Test, 0, 0);
    let mut row = |len: usize| -> Vec<f32> { (0..len).map(|_| s.range_f32(-1.0, 1.0)).collect() };
    for _ in 0..rows {
        let (o, a, r, o2) = (row(n * od), row(n * ad), row(n), row(n * od));
        let term: Vec<bool> = r.iter().map(|&x| x > 0.98).collect();
        replay.add_row(&o, &a, &r, &o2, &term, &vec![false; n]);
    }
    let (reps, steps) = if quick { (2, 10) } else { (3, 50) };
    SKRL_GRAD_STEPS_PER_S
        .iter()
        .map(|&(threads, skrl)| {
            let mut l = SacLearner::new(&cfg, od, ad, 1);
            l.set_threads(threads);
            for _ in 0..3 {
                l.gradient_step(&replay);
            }
            let mut best = 0.0f64;
            for _ in 0..reps {
                let t0 = Instant::now();
                for _ in 0..steps {
                    l.gradient_step(&replay);
                }
                best = best.max(steps as f64 / t0.elapsed().as_secs_f64());
            }
            Case {
                threads,
                batch: cfg.batch_size as usize,
                grad_steps_per_s: best,
                skrl_grad_steps_per_s: skrl,
                ratio: best / skrl,
            }
        })
        .collect()
}

/// MACs per sample of a network of layer widths `sizes`.
fn macs(sizes: &[usize]) -> f64 {
    sizes.windows(2).map(|w| (w[0] * w[1]) as f64).sum()
}

/// The FLOP floor of one SAC timestep: the actor's forward on `envs` observations, and
/// `gradient_steps` steps at `batch` of what a step must compute at least: the target actor
/// and both target critics forward; both critics forward, weight and input gradients (no
/// input gradient of the first layer); the actor forward, both critics forward and their
/// input gradients down to the action, and the actor's weight and input gradients. 2 FLOPs
/// per MAC; biases, activations, Adam and the env are not counted.
pub fn timestep_flops(
    obs: usize,
    act: usize,
    hidden: &[usize],
    envs: usize,
    batch: usize,
    steps: usize,
) -> f64 {
    let net = |inp: usize, out: usize| {
        let mut s = vec![inp];
        s.extend(hidden);
        s.push(out);
        s
    };
    let (a, c) = (net(obs, act), net(obs + act, 1));
    let (ma, mc) = (macs(&a), macs(&c));
    let first = |s: &[usize]| (s[0] * s[1]) as f64;
    let target = ma + 2.0 * mc;
    let critic = 2.0 * (mc + mc + (mc - first(&c)));
    let actor = ma + 2.0 * mc + 2.0 * mc + ma + (ma - first(&a));
    2.0 * (envs as f64 * ma + (steps * batch) as f64 * (target + critic + actor))
}

/// Whole SAC timesteps at one thread count.
#[derive(Clone, Debug, Serialize)]
pub struct TimestepCase {
    /// Threads.
    pub threads: usize,
    /// Envs acting per timestep.
    pub envs: usize,
    /// Gradient-step batch.
    pub batch: usize,
    /// Median over the trials, ms per timestep.
    pub ms: f64,
    /// Best trial, ms per timestep.
    pub best_ms: f64,
    /// FMA peak at the kernels' width for this thread count (same run: the higher of a
    /// measurement before the timesteps and one after), GFLOP/s.
    pub peak_gflops: f64,
    /// The timestep's floor at that peak ([`timestep_flops`]), ms.
    pub floor_ms: f64,
    /// `ms / floor_ms` (the target at 2 threads is ≤ 1.5).
    pub over_floor: f64,
    /// Of the median trial's timestep: acting (observation copy, inference, noise), ms.
    pub acting_ms: f64,
    /// ... the env step, the replay write and the episode bookkeeping, ms ...
    pub env_ms: f64,
    /// ... and the gradient steps, ms (the three add up to `ms` but for the loop itself).
    pub learning_ms: f64,
}

/// Fills the rest of `replay` with copies of one transition (observations `obs` to
/// themselves, zero actions and rewards, no ending), so that it has wrapped: a paper-size run
/// spends all but its first `buffer_size / num_envs` timesteps (244 of 650k) with a full
/// buffer, where a write overwrites memory already mapped; while it fills, each write
/// also maps new memory (page faults), which a timestep of the run almost never pays.
fn fill_replay(replay: &mut ReplayBuffer, obs: &[f32], act_dim: usize) {
    let n = obs.len() / crate::flight::OBS_DIM;
    let (a, r, f) = (vec![0.0f32; n * act_dim], vec![0.0f32; n], vec![false; n]);
    while replay.len() < replay.capacity() {
        replay.add_row(obs, &a, &r, obs, &f, &f);
    }
}

/// Times whole timesteps of the SAC spec `spec` (`trials` of `steps` timesteps per thread
/// count, in turns) after `warmup` timesteps, the replay then filled to capacity (see
/// `fill_replay`): the steady state of a run.
pub fn measure_timesteps(spec: &Path, quick: bool) -> Result<Vec<TimestepCase>> {
    let path = spec;
    let mut spec = Spec::load(path)?;
    if spec.algo != crate::experiment::spec::Algo::Sac {
        return Err(crate::base::error::Error::Usage(format!(
            "--spec {}: algo = {:?}; bench sac times a SAC spec (algo = \"sac\")",
            path.display(),
            spec.algo
        )));
    }
    spec.sac.random_timesteps = 0;
    spec.sac.learning_starts = 0;
    let cfg = spec.sac.clone();
    let env = DuctFlight::new(&spec.flight());
    let (od, ad) = (crate::flight::OBS_DIM, crate::flight::ACT_DIM);
    let n = cfg.num_envs as usize;
    let hidden: Vec<usize> = cfg.hidden.iter().map(|&h| h as usize).collect();
    let flops = timestep_flops(
        od,
        ad,
        &hidden,
        n,
        cfg.batch_size as usize,
        cfg.gradient_steps as usize,
    );
    let (warmup, trials, steps) = if quick { (4, 3, 5) } else { (30, 5, 20) };
    let thread_counts = [1, 2];
    let peaks_before = thread_counts.map(|t| super::nn::measure_peak_threads(true, t));
    let mut runs: Vec<(usize, SacLearner, VecEnv<'_, DuctFlight>, ReplayBuffer)> = thread_counts
        .map(|threads| {
            let mut l = SacLearner::new(&cfg, od, ad, 1);
            l.set_threads(threads);
            let mut v = VecEnv::new(&env, n, 1, threads);
            let mut replay = ReplayBuffer::new(cfg.buffer_rows(), n, od, ad);
            for _ in 0..warmup {
                l.timestep(&mut v, &mut replay);
            }
            fill_replay(&mut replay, v.obs(), ad);
            (threads, l, v, replay)
        })
        .into_iter()
        .collect();
    // Per trial: ms per timestep, then its acting, env and learning parts.
    let mut times = vec![Vec::new(); runs.len()];
    for _ in 0..trials {
        for (i, (_, l, v, replay)) in runs.iter_mut().enumerate() {
            let mut parts = [0.0f64; 3];
            let t0 = Instant::now();
            for _ in 0..steps {
                l.timestep(v, replay);
                let s = l.last_timestep_seconds();
                for (p, x) in parts.iter_mut().zip([s.acting, s.env, s.learning]) {
                    *p += x;
                }
            }
            let per_step = |x: f64| x * 1e3 / steps as f64;
            let total = per_step(t0.elapsed().as_secs_f64());
            times[i].push([
                total,
                per_step(parts[0]),
                per_step(parts[1]),
                per_step(parts[2]),
            ]);
        }
    }
    Ok(runs
        .iter()
        .zip(times)
        .enumerate()
        .map(|(i, ((threads, ..), mut t))| {
            t.sort_by(|a, b| a[0].total_cmp(&b[0]));
            // The higher of a measurement before the timesteps and one after (a neighbour that
            // took a core during one lowers that one).
            let before = peaks_before[i];
            let peak = before.max(super::nn::measure_peak_threads(true, *threads));
            let floor_ms = flops / (peak * 1e9) * 1e3;
            let median = t[t.len() / 2];
            let ms = median[0];
            TimestepCase {
                threads: *threads,
                envs: n,
                batch: cfg.batch_size as usize,
                ms,
                best_ms: t[0][0],
                peak_gflops: peak,
                floor_ms,
                over_floor: ms / floor_ms,
                acting_ms: median[1],
                env_ms: median[2],
                learning_ms: median[3],
            }
        })
        .collect())
}

/// `bench sac`'s report (its `--format json` object).
#[derive(Clone, Debug, Serialize)]
pub struct SacReport {
    /// Where it ran.
    pub machine: super::machine::Machine,
    /// Gradient steps per second beside skrl's.
    pub gradient_steps: Vec<Case>,
    /// Whole timesteps at the paper's size beside their floor.
    pub timesteps: Vec<TimestepCase>,
}

/// Runs the benchmark and prints a table (or one [`SacReport`] JSON object with `json`).
pub fn run_bench(spec: &Path, json: bool, quick: bool) -> Result<()> {
    let timesteps = measure_timesteps(spec, quick)?;
    let report = SacReport {
        machine: super::machine::this(),
        gradient_steps: measure(quick),
        timesteps,
    };
    if json {
        println!(
            "{}",
            serde_json::to_string(&report).expect("report serialises")
        );
        return Ok(());
    }
    let cases = &report.gradient_steps;
    println!("SAC gradient steps per second, batch 512, networks 256-128 ELU, buffer 1e6 (best of the repetitions)");
    println!(
        "{:>7} {:>6} {:>10} {:>10} {:>7}",
        "threads", "batch", "ductbench", "skrl", "ratio"
    );
    for c in cases {
        println!(
            "{:>7} {:>6} {:>10.1} {:>10.1} {:>7.2}",
            c.threads, c.batch, c.grad_steps_per_s, c.skrl_grad_steps_per_s, c.ratio
        );
    }
    println!(
        "skrl: skrl 2.1.1 + torch 2.15.0 measured on this project's 2-core CPU, sampling with replacement (skrl's default sampling: {:.1} / {:.1})",
        SKRL_DEFAULT_SAMPLING_GRAD_STEPS_PER_S[0].1, SKRL_DEFAULT_SAMPLING_GRAD_STEPS_PER_S[1].1
    );
    println!(
        "SAC timesteps of {} (acting + env + replay + gradient step; median of the trials, and its parts in ms)",
        spec.display()
    );
    println!(
        "{:>7} {:>6} {:>6} {:>9} {:>9} {:>10} {:>9} {:>9} {:>9} {:>9}",
        "threads",
        "envs",
        "batch",
        "ms",
        "best ms",
        "floor ms",
        "x floor",
        "acting",
        "env",
        "learning"
    );
    for c in &report.timesteps {
        println!(
            "{:>7} {:>6} {:>6} {:>9.2} {:>9.2} {:>10.2} {:>9.2} {:>9.2} {:>9.2} {:>9.2}",
            c.threads,
            c.envs,
            c.batch,
            c.ms,
            c.best_ms,
            c.floor_ms,
            c.over_floor,
            c.acting_ms,
            c.env_ms,
            c.learning_ms
        );
    }
    println!(
        "floor: the timestep's network FLOPs at the FMA peak measured for its thread count ({})",
        report.machine.isa_path
    );
    Ok(())
}
