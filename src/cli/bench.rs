//! `ductbench bench env|nn|ppo|sac`: speed figures measured in the same run as their baselines.

use crate::batch::VecEnv;
use crate::error::Result;
use crate::flight::DuctFlight;
use crate::seed::{stream, Component};
use crate::spec::Spec;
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
    /// Env steps per second of the batch env (random actions, no network), 1 and 2 threads.
    Env {
        /// Spec whose env is stepped.
        #[arg(long, default_value = "bench-spec/paper-ppo.toml")]
        spec: PathBuf,
        /// Number of envs.
        #[arg(long, default_value_t = 4096)]
        envs: usize,
        /// Batch steps timed per thread count.
        #[arg(long, default_value_t = 500)]
        steps: usize,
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
        BenchWhat::Env {
            spec,
            envs,
            steps,
            format,
        } => bench_env(&spec, envs, steps, format == "json"),
        BenchWhat::Nn { quick, format } => crate::nn::bench::run_bench(format == "json", quick),
    }
}

fn bench_env(spec: &std::path::Path, n: usize, steps: usize, json: bool) -> Result<()> {
    if n == 0 || n >= 65536 {
        return Err(crate::error::Error::Usage(format!(
            "--envs {n}: allowed 1..=65535"
        )));
    }
    let spec = Spec::load(spec)?;
    let env = DuctFlight::new(&spec);
    let mut rng = stream(1, Component::RandomAction, 0, 0);
    let pool: Vec<f32> = (0..n * 4 * 16).map(|_| rng.range_f32(-1.0, 1.0)).collect();
    let mut rows = Vec::new();
    for threads in [1usize, 2] {
        let mut v = VecEnv::new(&env, n, 1, threads);
        for k in 0..20 {
            v.step(&pool[(k % 16) * n * 4..(k % 16 + 1) * n * 4]);
        }
        let t0 = Instant::now();
        for k in 0..steps {
            v.step(&pool[(k % 16) * n * 4..(k % 16 + 1) * n * 4]);
        }
        let secs = t0.elapsed().as_secs_f64();
        let sps = (n * steps) as f64 / secs;
        rows.push((
            threads,
            sps,
            secs * 1e9 / (n * steps) as f64 * threads as f64,
        ));
    }
    if json {
        let cases: Vec<String> = rows
            .iter()
            .map(|(t, s, ns)| format!("{{\"threads\":{t},\"env_steps_per_s\":{s:.0},\"ns_per_env_step_per_thread\":{ns:.1}}}"))
            .collect();
        println!(
            "{{\"envs\":{n},\"steps\":{steps},\"cases\":[{}]}}",
            cases.join(",")
        );
    } else {
        println!(
            "batch env, {n} envs, random actions, {steps} batch steps, spec {}",
            spec.name
        );
        println!(
            "{:>8} {:>16} {:>22}",
            "threads", "env steps/s", "ns/env step/thread"
        );
        for (t, s, ns) in &rows {
            println!("{t:>8} {:>16.0} {ns:>22.1}", s);
        }
        println!("2-thread / 1-thread: {:.2}x", rows[1].1 / rows[0].1);
    }
    Ok(())
}
