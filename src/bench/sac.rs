//! `ductbench bench sac`: SAC gradient steps per second at batch 512 with the paper's networks
//! (actor 20 → 256 → 128 → 4, twin critics 24 → 256 → 128 → 1 and their targets), replay
//! sampling included, on 1 and 2 threads, beside skrl on the same CPU.
//!
//! The replay buffer holds 1e6 transitions of random data (full, as in the paper's run after
//! its first 1e6 transitions); each timed step is [`SacLearner::gradient_step`].

use crate::base::error::Result;
use crate::base::seed::{stream, Component};
use crate::learn::sac::{ReplayBuffer, SacConfig, SacLearner};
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

/// Runs the benchmark and prints a table (or one JSON array with `json`).
pub fn run_bench(json: bool, quick: bool) -> Result<()> {
    let cases = measure(quick);
    if json {
        println!(
            "{}",
            serde_json::to_string(&cases).expect("report serialises")
        );
        return Ok(());
    }
    println!("SAC gradient steps per second, batch 512, networks 256-128 ELU, buffer 1e6 (best of the repetitions)");
    println!(
        "{:>7} {:>6} {:>10} {:>10} {:>7}",
        "threads", "batch", "ductbench", "skrl", "ratio"
    );
    for c in &cases {
        println!(
            "{:>7} {:>6} {:>10.1} {:>10.1} {:>7.2}",
            c.threads, c.batch, c.grad_steps_per_s, c.skrl_grad_steps_per_s, c.ratio
        );
    }
    println!(
        "skrl: skrl 2.1.1 + torch 2.15.0 measured on this project's 2-core CPU, sampling with replacement (skrl's default sampling: {:.1} / {:.1})",
        SKRL_DEFAULT_SAMPLING_GRAD_STEPS_PER_S[0].1, SKRL_DEFAULT_SAMPLING_GRAD_STEPS_PER_S[1].1
    );
    Ok(())
}
