//! `ductbench bench ppo`: seconds per PPO update (rollout + learning) beside the floor that
//! the FMA peak measured in the same run sets for its network work.

use crate::base::error::Result;
use crate::env::batch::VecEnv;
use crate::experiment::spec::Spec;
use crate::flight::DuctFlight;
use crate::learn::ppo::PpoConfig;
use serde::Serialize;
use std::path::Path;

/// FLOPs of one PPO update (MACs × 2): one actor and one critic forward per collected sample,
/// and per epoch forward + backward of both on every sample.
pub fn ppo_update_flops(cfg: &PpoConfig, obs: usize, act: usize) -> f64 {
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

/// One timed update.
#[derive(Clone, Debug, Serialize)]
pub struct Update {
    /// Rollout (acting + env), s.
    pub rollout_s: f64,
    /// Learning (GAE, epochs of minibatches), s.
    pub learn_s: f64,
    /// Both, s.
    pub total_s: f64,
    /// Network work per second over the whole update, GFLOP/s.
    pub gflops: f64,
}

/// `bench ppo`'s report (its `--format json` object).
#[derive(Clone, Debug, Serialize)]
pub struct PpoReport {
    /// Where it ran.
    pub machine: super::machine::Machine,
    /// Envs, rollout steps, epochs, minibatches.
    pub sizes: [u32; 4],
    /// Hidden widths.
    pub hidden: Vec<u32>,
    /// Threads of the timed updates.
    pub threads: usize,
    /// Network work of one update ([`ppo_update_flops`]), GFLOP.
    pub gflop_per_update: f64,
    /// FMA peak at the kernels' width, one thread, GFLOP/s (same run: the higher of a
    /// measurement before the updates and one after).
    pub peak1_gflops: f64,
    /// FMA peak at the kernels' width, `threads` threads at once, GFLOP/s (same run, the
    /// higher of one before and one after).
    pub peak_gflops: f64,
    /// The update's floor at the one-thread peak, s.
    pub floor1_s: f64,
    /// The update's floor at the `threads`-thread peak, s.
    pub floor_s: f64,
    /// Every timed update, in order.
    pub updates: Vec<Update>,
    /// The best update, s.
    pub best_s: f64,
    /// The median update (the upper middle one of an even count), s.
    pub median_s: f64,
    /// `median_s / floor_s`.
    pub median_over_floor: f64,
    /// `best_s / floor_s` (the target is ≤ 1.25).
    pub best_over_floor: f64,
    /// The best update's GFLOP/s as a fraction of `peak_gflops`.
    pub fraction_of_peak: f64,
    /// Solo periods the thread team's governor entered over the run.
    pub governor_solo_periods: u64,
}

/// Times `updates` PPO updates of `spec` (overrides: env count, rollout length) on `threads`
/// threads, after measuring the FMA peaks.
pub fn measure(
    spec: &Path,
    updates: u32,
    threads: usize,
    envs: Option<u32>,
    rollout: Option<u32>,
) -> Result<PpoReport> {
    let mut spec = Spec::load(spec)?;
    if let Some(n) = envs {
        spec.ppo.num_envs = n;
    }
    if let Some(r) = rollout {
        spec.ppo.rollout_steps = r;
    }
    spec.ppo.updates = updates.max(1);
    spec.ppo.checkpoints = vec![spec.ppo.updates];
    spec.validate_at(Path::new("<bench ppo>"))?;
    let env = DuctFlight::new(&spec.flight());
    let cfg = &spec.ppo;
    let (od, ad) = (crate::flight::OBS_DIM, crate::flight::ACT_DIM);
    let mut learner = crate::learn::ppo::PpoLearner::new(cfg, od, ad, 1);
    learner.set_threads(threads);
    let mut venv = VecEnv::new(&env, cfg.num_envs as usize, 1, threads);
    eprintln!("measuring the FMA peaks...");
    let peak1 = super::nn::measure_peak(true);
    let peak = super::nn::measure_peak_threads(true, threads);
    let flops = ppo_update_flops(cfg, od, ad);
    let mut timed = Vec::new();
    for _ in 0..spec.ppo.updates {
        let st = learner.update(&mut venv);
        let t = st.rollout_s + st.learn_s;
        eprintln!("update {}: {t:.2} s", st.update);
        timed.push(Update {
            rollout_s: st.rollout_s,
            learn_s: st.learn_s,
            total_s: t,
            gflops: flops / t / 1e9,
        });
    }
    // The peaks again after the updates: a neighbour that took a core during one measurement
    // lowers that one, so the higher of the two is the machine's (a floor that is not too low).
    let peak1 = peak1.max(super::nn::measure_peak(true));
    let peak = peak.max(super::nn::measure_peak_threads(true, threads));
    let mut sorted: Vec<f64> = timed.iter().map(|u| u.total_s).collect();
    sorted.sort_by(f64::total_cmp);
    let (best, median) = (sorted[0], sorted[sorted.len() / 2]);
    let floor = flops / (peak * 1e9);
    Ok(PpoReport {
        machine: super::machine::this(),
        sizes: [
            cfg.num_envs,
            cfg.rollout_steps,
            cfg.learning_epochs,
            cfg.mini_batches,
        ],
        hidden: cfg.hidden.clone(),
        threads,
        gflop_per_update: flops / 1e9,
        peak1_gflops: peak1,
        peak_gflops: peak,
        floor1_s: flops / (peak1 * 1e9),
        floor_s: floor,
        updates: timed,
        best_s: best,
        best_over_floor: best / floor,
        median_s: median,
        median_over_floor: median / floor,
        fraction_of_peak: floor / best,
        governor_solo_periods: crate::nn::par::governor::solo_periods(),
    })
}

/// Runs the benchmark and prints a table, or with `json` one [`PpoReport`] object.
pub fn run_bench(
    spec: &Path,
    updates: u32,
    threads: usize,
    envs: Option<u32>,
    rollout: Option<u32>,
    json: bool,
) -> Result<()> {
    let r = measure(spec, updates, threads, envs, rollout)?;
    if json {
        println!("{}", serde_json::to_string(&r).expect("report serialises"));
        return Ok(());
    }
    let [n, steps, epochs, mb] = r.sizes;
    println!(
        "PPO update: {n} envs × {steps} steps, {epochs} epochs × {mb} mini-batches, hidden {:?}, {} threads",
        r.hidden, r.threads
    );
    println!(
        "{:>7} {:>11} {:>9} {:>9} {:>12}",
        "update", "rollout_s", "learn_s", "total_s", "GFLOP/s"
    );
    for (i, u) in r.updates.iter().enumerate() {
        println!(
            "{:>7} {:>11.2} {:>9.2} {:>9.2} {:>12.1}",
            i + 1,
            u.rollout_s,
            u.learn_s,
            u.total_s,
            u.gflops
        );
    }
    let t = r.threads;
    println!("network work per update: {:.1} GFLOP", r.gflop_per_update);
    println!(
        "measured FMA peak at the kernels' width: {:.1} GFLOP/s on one thread, {:.1} on {t} (floor {:.1} s and {:.1} s per update)",
        r.peak1_gflops, r.peak_gflops, r.floor1_s, r.floor_s
    );
    println!(
        "best update: {:.2} s = {:.2}× the floor at the {t}-thread peak ({:.0} % of that peak; {:.2}× the one-thread floor); the team governor went solo {} times",
        r.best_s,
        r.best_over_floor,
        100.0 * r.fraction_of_peak,
        r.best_s / r.floor1_s,
        r.governor_solo_periods
    );
    println!(
        "median update of {}: {:.2} s = {:.2}× the floor at the {t}-thread peak",
        r.updates.len(),
        r.median_s,
        r.median_over_floor
    );
    println!("machine: {} ({})", r.machine.cpu_model, r.machine.isa_path);
    Ok(())
}
