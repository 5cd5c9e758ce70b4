//! `ductbench bench env|nn|ppo|sac`: speed figures measured in the same run as their baselines.

use crate::base::error::Result;
use crate::base::seed::{stream, Component};
use crate::env::batch::VecEnv;
use crate::env::Env;
use crate::experiment::spec::Spec;
use crate::flight::DuctFlight;
use std::path::PathBuf;
use std::time::Instant;

/// Arguments of `ductbench bench`.
#[derive(Debug, clap::Args)]
pub struct BenchArgs {
    /// What to measure.
    #[command(subcommand)]
    pub what: BenchWhat,
}

/// The benchmarks.
#[derive(Debug, clap::Subcommand)]
pub enum BenchWhat {
    /// Env steps per second of the batch env (random actions, no network), 1 and 2 threads:
    /// the median and the best of repeated trials; also the mean episode length, what one
    /// reset (a new duct) costs and whether the batch got huge pages.
    Env {
        /// Spec whose env is stepped.
        #[arg(long, default_value = "bench-spec/paper-ppo.toml")]
        spec: PathBuf,
        /// Number of envs.
        #[arg(long, default_value_t = 4096)]
        envs: usize,
        /// Batch steps per timed trial (≥ 1).
        #[arg(long, default_value_t = 500)]
        steps: usize,
        /// Timed trials per thread count, taken in turns (1 thread, 2 threads, 1, 2, …) so a
        /// slow phase of a shared machine falls on both; the figures are their median and
        /// best (1..=100).
        #[arg(long, default_value_t = 5)]
        repeat: usize,
        /// Print one JSON object instead of a table.
        #[arg(long, value_parser = ["table", "json"], default_value = "table")]
        format: String,
    },
    /// Seconds per PPO update (rollout + learning) beside the floor set by the measured FMA peak.
    Ppo {
        /// Spec (default: the paper's sizes, 4096 envs × 256 steps, 8 epochs, 2 mini-batches).
        #[arg(long, default_value = "bench-spec/paper-ppo.toml")]
        spec: PathBuf,
        /// Updates timed (each ≈ a minute at the paper's size on 2 cores).
        #[arg(long, default_value_t = 1)]
        updates: u32,
        /// Threads.
        #[arg(long, default_value_t = 2)]
        threads: usize,
        /// Override the spec's env count (smaller = faster benchmark, same per-sample work).
        #[arg(long)]
        envs: Option<u32>,
        /// Override the spec's rollout length.
        #[arg(long)]
        rollout: Option<u32>,
    },
    /// Gradient steps per second of SAC at batch 512 beside skrl's on this CPU.
    Sac {
        /// Fewer repetitions.
        #[arg(long)]
        quick: bool,
        /// Print one JSON object instead of a table.
        #[arg(long, value_parser = ["table", "json"], default_value = "table")]
        format: String,
    },
    /// GFLOP/s of the NN engine's forward+backward vs a BLAS-like reference and the FMA peak.
    Nn {
        /// Fewer repetitions (noisier, seconds instead of a minute).
        #[arg(long)]
        quick: bool,
        /// Print one JSON object instead of a table.
        #[arg(long, value_parser = ["table", "json"], default_value = "table")]
        format: String,
    },
}

/// Runs `ductbench bench`.
pub fn run(args: BenchArgs) -> Result<()> {
    match args.what {
        BenchWhat::Ppo {
            spec,
            updates,
            threads,
            envs,
            rollout,
        } => bench_ppo(&spec, updates, threads, envs, rollout),
        BenchWhat::Sac { quick, format } => crate::bench::sac::run_bench(format == "json", quick),
        BenchWhat::Env {
            spec,
            envs,
            steps,
            repeat,
            format,
        } => bench_env(&spec, envs, steps, repeat, format == "json"),
        BenchWhat::Nn { quick, format } => crate::bench::nn::run_bench(format == "json", quick),
    }
}

fn bench_env(
    spec: &std::path::Path,
    n: usize,
    steps: usize,
    repeat: usize,
    json: bool,
) -> Result<()> {
    if n == 0 || n >= 65536 {
        return Err(crate::base::error::Error::Usage(format!(
            "--envs {n}: allowed 1..=65535"
        )));
    }
    if steps == 0 {
        return Err(crate::base::error::Error::Usage(
            "--steps 0: allowed 1 or more".into(),
        ));
    }
    if !(1..=100).contains(&repeat) {
        return Err(crate::base::error::Error::Usage(format!(
            "--repeat {repeat}: allowed 1..=100"
        )));
    }
    let spec = Spec::load(spec)?;
    let env = DuctFlight::new(&spec.flight());
    let mut rng = stream(1, Component::RandomAction, 0, 0);
    let pool: Vec<f32> = (0..n * 4 * 16).map(|_| rng.range_f32(-1.0, 1.0)).collect();
    let actions = |k: usize| &pool[(k % 16) * n * 4..(k % 16 + 1) * n * 4];
    const THREADS: [usize; 2] = [1, 2];
    let mut batches: Vec<VecEnv<'_, DuctFlight>> = THREADS
        .iter()
        .map(|&t| {
            let mut v = VecEnv::new(&env, n, 1, t);
            for k in 0..20 {
                v.step(actions(k));
            }
            v
        })
        .collect();
    let huge = batches[0].huge_pages();
    // trials[t][r]: env steps per second of trial r with THREADS[t] threads.
    let mut trials = vec![Vec::with_capacity(repeat); THREADS.len()];
    let mut ends = 0u64;
    let mut k = 20;
    for _ in 0..repeat {
        for (v, out) in batches.iter_mut().zip(&mut trials) {
            let t0 = Instant::now();
            for _ in 0..steps {
                v.step(actions(k));
                k += 1;
                ends += v
                    .steps()
                    .iter()
                    .filter(|s| s.terminated || s.truncated)
                    .count() as u64;
            }
            out.push((n * steps) as f64 / t0.elapsed().as_secs_f64());
        }
    }
    // Per thread count: (threads, median, best, worst, ns per env step per thread at the median).
    let rows: Vec<(usize, f64, f64, f64, f64)> = THREADS
        .iter()
        .zip(&trials)
        .map(|(&t, x)| {
            let mut s = x.clone();
            s.sort_by(f64::total_cmp);
            let m = s.len();
            let med = if m % 2 == 1 {
                s[m / 2]
            } else {
                0.5 * (s[m / 2 - 1] + s[m / 2])
            };
            (t, med, s[m - 1], s[0], 1e9 / med * t as f64)
        })
        .collect();
    // Episodes end (and reset, drawing a new duct) this often; one reset's cost, timed alone
    // on fresh episode keys, says how much of a step that is.
    let episode_steps = (THREADS.len() * repeat * n * steps) as f64 / ends.max(1) as f64;
    let resets = 4096u32;
    let t0 = Instant::now();
    let mut sink = 0.0;
    for i in 0..resets {
        let key = crate::env::EpisodeKey::train(1, i % n as u32, 1_000_000 + (i / n as u32) as u64);
        sink += env.reset(&key).dynamics.p.x;
    }
    let reset_ns = t0.elapsed().as_secs_f64() * 1e9 / resets as f64;
    std::hint::black_box(sink);
    if json {
        let cases: Vec<String> = rows
            .iter()
            .zip(&trials)
            .map(|((t, med, best, worst, ns), x)| {
                let list: Vec<String> = x.iter().map(|v| format!("{v:.0}")).collect();
                format!(
                    "{{\"threads\":{t},\"env_steps_per_s\":{med:.0},\"best_env_steps_per_s\":{best:.0},\"worst_env_steps_per_s\":{worst:.0},\"ns_per_env_step_per_thread\":{ns:.1},\"trials\":[{}]}}",
                    list.join(",")
                )
            })
            .collect();
        println!(
            "{{\"envs\":{n},\"steps\":{steps},\"repeat\":{repeat},\"mean_episode_steps\":{episode_steps:.1},\"reset_ns\":{reset_ns:.0},\"huge_page_regions\":[{},{}],\"cases\":[{}]}}",
            huge.0,
            huge.1,
            cases.join(",")
        );
    } else {
        println!(
            "batch env, {n} envs, random actions, {repeat} trials of {steps} batch steps per \
             thread count (in turns), spec {}",
            spec.name
        );
        println!(
            "{:>8} {:>14} {:>14} {:>14} {:>20}",
            "threads", "median /s", "best /s", "worst /s", "ns/env step/thread"
        );
        for (t, med, best, worst, ns) in &rows {
            println!("{t:>8} {med:>14.0} {best:>14.0} {worst:>14.0} {ns:>20.1}");
        }
        println!("(env steps per second)");
        println!(
            "2-thread / 1-thread (medians): {:.2}x",
            rows[1].1 / rows[0].1
        );
        println!(
            "episodes last {episode_steps:.1} steps on average; each reset (a new duct) costs \
             {reset_ns:.0} ns on one thread, ≈{:.0} ns per env step",
            reset_ns / episode_steps
        );
        if huge.1 > 0 {
            println!(
                "huge pages: the kernel moved {} of the batch's {} 2 MiB regions onto them{}",
                huge.0,
                huge.1,
                if huge.0 * 2 < huge.1 {
                    " (fewer than half: steps may run ≈1.1-1.2x slower)"
                } else {
                    ""
                }
            );
        }
    }
    Ok(())
}

/// FLOPs of one PPO update (MACs × 2): one actor and one critic forward per collected sample,
/// and per epoch forward + backward of both on every sample.
pub fn ppo_update_flops(cfg: &crate::learn::ppo::PpoConfig, obs: usize, act: usize) -> f64 {
    let h: Vec<usize> = cfg.hidden.iter().map(|&x| x as usize).collect();
    let macs = |sizes: &[usize]| sizes.windows(2).map(|w| (w[0] * w[1]) as f64).sum::<f64>();
    let net = |out: usize| {
        let mut s = vec![obs];
        s.extend(&h);
        s.push(out);
        s
    };
    let (a, c) = (net(act), net(1));
    let fwd = macs(&a) + macs(&c);
    // Backward: weight gradients for every layer, input gradients for all but the first.
    let bwd = |s: &[usize]| 2.0 * macs(s) - (s[0] * s[1]) as f64;
    let samples = cfg.num_envs as f64 * cfg.rollout_steps as f64;
    2.0 * samples * (fwd + cfg.learning_epochs as f64 * (fwd + bwd(&a) + bwd(&c)))
}

fn bench_ppo(
    spec: &std::path::Path,
    updates: u32,
    threads: usize,
    envs: Option<u32>,
    rollout: Option<u32>,
) -> Result<()> {
    let mut spec = Spec::load(spec)?;
    if let Some(n) = envs {
        spec.ppo.num_envs = n;
    }
    if let Some(r) = rollout {
        spec.ppo.rollout_steps = r;
    }
    spec.ppo.updates = updates.max(1);
    spec.ppo.checkpoints = vec![spec.ppo.updates];
    spec.validate_at(std::path::Path::new("<bench ppo>"))?;
    let env = DuctFlight::new(&spec.flight());
    let cfg = &spec.ppo;
    let mut learner =
        crate::learn::ppo::PpoLearner::new(cfg, crate::flight::OBS_DIM, crate::flight::ACT_DIM, 1);
    learner.set_threads(threads);
    let mut venv = VecEnv::new(&env, cfg.num_envs as usize, 1, threads);
    eprintln!("measuring the FMA peak...");
    let peak = crate::bench::nn::measure_machine_peak(true);
    let flops = ppo_update_flops(cfg, crate::flight::OBS_DIM, crate::flight::ACT_DIM);
    println!(
        "PPO update: {} envs × {} steps, {} epochs × {} mini-batches, hidden {:?}, {threads} threads",
        cfg.num_envs, cfg.rollout_steps, cfg.learning_epochs, cfg.mini_batches, cfg.hidden
    );
    println!(
        "{:>7} {:>11} {:>9} {:>9} {:>12}",
        "update", "rollout_s", "learn_s", "total_s", "GFLOP/s"
    );
    let mut totals = Vec::new();
    for _ in 0..spec.ppo.updates {
        let st = learner.update(&mut venv);
        let t = st.rollout_s + st.learn_s;
        totals.push(t);
        println!(
            "{:>7} {:>11.2} {:>9.2} {:>9.2} {:>12.1}",
            st.update,
            st.rollout_s,
            st.learn_s,
            t,
            flops / t / 1e9
        );
    }
    let best = totals.iter().copied().fold(f64::INFINITY, f64::min);
    println!("network work per update: {:.1} GFLOP", flops / 1e9);
    println!(
        "measured single-thread FMA peak of this machine: {peak:.1} GFLOP/s → physical floor {:.1} s per update on one core (the second vCPU adds ≈1.2–1.3×)",
        flops / (peak * 1e9)
    );
    println!(
        "best update: {best:.2} s = {:.2}× the one-thread floor",
        best / (flops / (peak * 1e9))
    );
    Ok(())
}
