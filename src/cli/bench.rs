//! `ductbench bench env|nn|ppo|sac`: speed figures measured in the same run as their baselines.

use crate::base::error::Result;
use std::path::PathBuf;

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
        /// Also measure the spec with `[randomize]` on (its ranges, else the defaults), in
        /// turns with it off, and print the ratio.
        #[arg(long)]
        randomize: bool,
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
        /// Print one JSON object instead of a table (with the machine, both peaks, the floor
        /// and each update).
        #[arg(long, value_parser = ["table", "json"], default_value = "table")]
        format: String,
    },
    /// Gradient steps per second of SAC at batch 512 beside skrl's on this CPU, and whole
    /// timesteps of a SAC spec (acting + env + replay + gradient step) beside their FLOP floor.
    Sac {
        /// Spec whose timesteps are timed (default: the paper's, 4096 envs, batch 512).
        #[arg(long, default_value = "bench-spec/paper-sac.toml")]
        spec: PathBuf,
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
            format,
        } => crate::bench::ppo::run_bench(&spec, updates, threads, envs, rollout, format == "json"),
        BenchWhat::Sac {
            spec,
            quick,
            format,
        } => crate::bench::sac::run_bench(&spec, format == "json", quick),
        BenchWhat::Env {
            spec,
            envs,
            steps,
            repeat,
            format,
            randomize,
        } => crate::bench::env::run_bench(&spec, envs, steps, repeat, format == "json", randomize),
        BenchWhat::Nn { quick, format } => crate::bench::nn::run_bench(format == "json", quick),
    }
}
