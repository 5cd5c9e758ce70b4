//! SAC tests: hand-computed pieces on a tiny linear network, the tanh-squash log-density
//! against its closed form, learning a toy task, and the determinism / resume contract of the
//! SAC training driver on the ci-size spec.

#![allow(clippy::needless_range_loop)] // index loops mirror the hand-written formulas

use crate::common;
use common::toy::{eval_return, PointMass};
use ductbench::base::io::f6;
use ductbench::experiment::eval::eval_columns;
use ductbench::experiment::spec::Spec;
use ductbench::flight::DuctFlight;
use ductbench::learn::policy::{MeanPolicy, HALF_LN_2PI};
use ductbench::learn::runfolder::{checkpoint_path, is_complete, TrainOptions};
use ductbench::learn::sac::learner::squashed_log_prob;
use ductbench::learn::sac::train::train_sac;
use ductbench::learn::sac::{Batch, SacConfig, SacLearner};
use ductbench::nn::Mlp;
use std::path::Path;
use std::time::Instant;

fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol * (1.0 + b.abs())
}

/// A 1-D learner whose actor and critics are single linear layers:
/// μ(s) = 0.5·s + 0.1, σ = 0.5; Q1(s, a) = s + 2a + 0.3, Q2 = 2s − a − 0.1 (both online and
/// target; the targets are then offset so that they differ from the online critics).
fn tiny(cfg: SacConfig) -> SacLearner {
    let mut l = SacLearner::new(&cfg, 1, 1, 7);
    l.actor = Mlp::from_params(&[1, 1], vec![0.5, 0.1]).unwrap();
    l.q1 = Mlp::from_params(&[2, 1], vec![1.0, 2.0, 0.3]).unwrap();
    l.q2 = Mlp::from_params(&[2, 1], vec![2.0, -1.0, -0.1]).unwrap();
    l.q1t = Mlp::from_params(&[2, 1], vec![1.0, 2.0, 0.5]).unwrap();
    l.q2t = Mlp::from_params(&[2, 1], vec![2.0, -1.0, 0.0]).unwrap();
    l.adam_actor = ductbench::nn::Adam::new(2, cfg.learning_rate);
    l.adam_q1 = ductbench::nn::Adam::new(3, cfg.learning_rate);
    l.adam_q2 = ductbench::nn::Adam::new(3, cfg.learning_rate);
    l.log_std = vec![(0.5f64).ln() as f32];
    l
}

fn tiny_cfg() -> SacConfig {
    SacConfig {
        num_envs: 1,
        hidden: vec![4],
        batch_size: 3,
        learning_rate: 1e-3,
        ..SacConfig::default()
    }
}

fn tiny_batch() -> Batch {
    Batch {
        obs: vec![1.0, -0.5, 0.2],
        actions: vec![0.3, 0.1, -0.4],
        rewards: vec![1.0, 2.0, -1.0],
        next_obs: vec![0.4, 2.0, -1.0],
        terminated: vec![false, true, false],
        truncated: vec![false, false, true],
    }
}

fn gauss_logp(a: f64, mu: f64, sd: f64) -> f64 {
    -(a - mu) * (a - mu) / (2.0 * sd * sd) - sd.ln() - HALF_LN_2PI
}

#[test]
fn twin_critic_target_matches_hand_computed_values() {
    let eps = [0.2f32, -1.0, 0.7];
    let b = tiny_batch();
    let sd = 0.5f32 as f64;
    // By hand: a' = μ(s') + σε', y = r + γ(min(Q1t, Q2t)(s', a') − α·logπ(a')), masked rows y = r.
    let hand = |i: usize| {
        let s = b.next_obs[i] as f64;
        let mu = 0.5 * s + 0.1;
        let a = mu + sd * eps[i] as f64;
        let q1 = s + 2.0 * a + 0.5;
        let q2 = 2.0 * s - a;
        let logp = gauss_logp(a, mu, sd);
        b.rewards[i] as f64 + 0.99 * (q1.min(q2) - 0.2 * logp)
    };
    let l = tiny(tiny_cfg());
    let y = l.targets(&b, &eps);
    assert!(close(y[0] as f64, hand(0), 1e-6), "{} vs {}", y[0], hand(0));
    assert_eq!(y[1], 2.0, "terminated: no bootstrap");
    assert_eq!(y[2], -1.0, "truncated: no bootstrap (skrl 1.4.3)");
    // Row 0 uses Q2 as the minimum, so the target is not just Q1's.
    let l = tiny(SacConfig {
        truncation_bootstrap: true,
        ..tiny_cfg()
    });
    let y = l.targets(&b, &eps);
    assert!(close(y[2] as f64, hand(2), 1e-6), "{} vs {}", y[2], hand(2));
    assert_eq!(y[1], 2.0, "terminated still masks");
}

#[test]
fn critic_entropy_and_polyak_match_hand_computed_values() {
    let cfg = tiny_cfg();
    let mut l = tiny(cfg.clone());
    let b = tiny_batch();
    let (e1, e2) = ([0.2f32, -1.0, 0.7], [-0.3f32, 0.8, 1.5]);
    let y = l.targets(&b, &e1);
    let (q1_0, q2_0) = (l.q1.clone(), l.q2.clone());
    let (q1t_0, q2t_0) = (l.q1t.clone(), l.q2t.clone());
    let log_alpha0 = l.log_alpha;
    let st = l.gradient_step_on(&b, &e1, &e2);
    assert_eq!(st.targets, y);

    // Critic loss by hand, with the initial linear critics.
    let mut lq = 0.0;
    for i in 0..3 {
        let (s, a) = (b.obs[i] as f64, b.actions[i] as f64);
        let (q1, q2) = (s + 2.0 * a + 0.3, 2.0 * s - a - 0.1);
        lq += ((q1 - y[i] as f64).powi(2) + (q2 - y[i] as f64).powi(2)) / 6.0;
    }
    assert!(
        close(st.critic_loss, lq, 1e-6),
        "{} vs {lq}",
        st.critic_loss
    );
    assert!(q1_0 != l.q1 && q2_0 != l.q2, "critics stepped");

    // Entropy loss: −log α · mean(logπ + H̄) with the pre-step actor's sample.
    let sd = 0.5f32 as f64;
    let mut m = 0.0;
    for i in 0..3 {
        let mu = 0.5 * b.obs[i] as f64 + 0.1;
        let a = mu + sd * e2[i] as f64;
        let lp = gauss_logp(a, mu, sd);
        assert!(
            close(st.logp[i], lp, 1e-6),
            "logp {i}: {} vs {lp}",
            st.logp[i]
        );
        m += (lp - 4.0) / 3.0;
    }
    let want = -(log_alpha0 as f64) * m;
    assert!(
        close(st.entropy_loss, want, 1e-6),
        "{} vs {want}",
        st.entropy_loss
    );
    // Adam's first step moves log α by −lr·sign(∂L/∂log α) = −lr·sign(−m) (|g| ≫ ε).
    let step = (l.log_alpha - log_alpha0) as f64;
    assert!((step - 1e-3 * m.signum()).abs() < 1e-6, "log α step {step}");
    assert_eq!(l.alpha, l.log_alpha.exp());
    assert_eq!(st.alpha, l.alpha as f64);

    // Polyak: θt ← θt·(1 − τ) + τ·θ with the updated critics, elementwise in f32.
    let tau = 0.005f32;
    for (tgt, old, src) in [(&l.q1t, &q1t_0, &l.q1), (&l.q2t, &q2t_0, &l.q2)] {
        for ((t, o), s) in tgt.params().iter().zip(old.params()).zip(src.params()) {
            assert_eq!(*t, *o * (1.0 - tau) + tau * *s);
        }
    }
    assert_eq!(l.grad_steps, 1);
    assert_eq!(st.lr, 1e-3);
    assert!(
        close(l.lr(), 1e-3 * (1.0 - 1e-6), 1e-12),
        "linear decay over 1e6 steps"
    );
}

#[test]
fn learning_rate_schedule_is_linear_to_zero() {
    let cfg = SacConfig {
        learning_rate: 3e-2,
        lr_decay_timesteps: 1_000_000,
        ..SacConfig::default()
    };
    assert_eq!(cfg.lr_at(0), 3e-2);
    assert!(close(cfg.lr_at(650_000), 3e-2 * 0.35, 1e-12));
    assert_eq!(cfg.lr_at(1_000_000), 0.0);
    assert_eq!(cfg.lr_at(2_000_000), 0.0);
    let c = SacConfig {
        lr_decay_timesteps: 0,
        ..cfg
    };
    assert_eq!(c.lr_at(5_000_000), 3e-2);
}

#[test]
fn tanh_squash_log_prob_matches_closed_form() {
    let mean = [0.3f32, -1.2, 0.0, 2.0];
    let ls = [(-0.5f64), 0.4];
    let u = [0.9f32, -0.1, -2.5, 1.0];
    let a: Vec<f32> = u.iter().map(|&x| (x as f64).tanh() as f32).collect();
    let mut out = [0.0f64; 2];
    squashed_log_prob(&mean, &ls, &u, &a, &mut out);
    for r in 0..2 {
        let mut want = 0.0;
        for j in 0..2 {
            let (m, x, l) = (mean[r * 2 + j] as f64, u[r * 2 + j] as f64, ls[j]);
            let t = x.tanh();
            want += -(x - m).powi(2) / (2.0 * (2.0 * l).exp())
                - l
                - 0.5 * (2.0 * std::f64::consts::PI).ln()
                - (1.0 - t * t + 1e-6).ln();
        }
        assert!(close(out[r], want, 1e-6), "row {r}: {} vs {want}", out[r]);
    }
    // The saved mean policy of a tanh-squash learner applies tanh, and round-trips.
    let cfg = SacConfig {
        tanh_squash: true,
        ..tiny_cfg()
    };
    let l = tiny(cfg);
    let p = l.mean_policy();
    assert!(p.tanh);
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("p.policy");
    p.save(&path).unwrap();
    let q = MeanPolicy::load(&path).unwrap();
    assert_eq!(p, q);
    let mut out = [0.0f32];
    q.act(&[3.0], &mut out);
    assert_eq!(out[0], (1.6f32 as f64).tanh() as f32);
    let mut plain = p.clone();
    plain.tanh = false;
    assert_eq!(
        plain.to_bytes().len() + 1,
        p.to_bytes().len(),
        "one flag byte"
    );
}

#[test]
fn learns_point_mass() {
    let env = PointMass::default();
    let cfg = SacConfig {
        num_envs: 8,
        timesteps: 2500,
        checkpoints: vec![2500],
        hidden: vec![64, 64],
        buffer_size: 100_000,
        batch_size: 128,
        learning_rate: 1e-3,
        lr_decay_timesteps: 0,
        log_interval: 100,
        ..SacConfig::default()
    };
    let seed = 1;
    let p0 = SacLearner::new(&cfg, 2, 1, seed).mean_policy();
    let before = eval_return(&env, &p0, seed, 32, 50);
    let dir = tempfile::tempdir().unwrap();
    let t = Instant::now();
    let mut after = f64::NAN;
    let mut ev = |p: &MeanPolicy, _k: u32| {
        after = eval_return(&env, p, seed, 32, 50);
        vec![("eval_return".to_string(), f6(after))]
    };
    train_sac(&env, &cfg, seed, &TrainOptions::new(dir.path()), &mut ev).unwrap();
    let secs = t.elapsed().as_secs_f64();
    if std::env::var_os("SAC_TEST_DEBUG").is_some() {
        eprintln!(
            "{}",
            std::fs::read_to_string(dir.path().join("train.csv")).unwrap()
        );
    }
    eprintln!("SAC point mass: eval return {before:.2} -> {after:.2} (max 50; a tuned PD controller gets 49.0) in {secs:.2} s");
    assert!(
        after > 45.0,
        "point mass return {after} (untrained {before})"
    );
}

fn ci_spec() -> Spec {
    Spec::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("bench-spec/ci-sac.toml")).unwrap()
}

fn run_ci(
    spec: &Spec,
    dir: &Path,
    threads: usize,
    resume: bool,
    stop: Option<u32>,
) -> ductbench::learn::sac::train::SacTrainSummary {
    let env = DuctFlight::new(&spec.flight());
    let mut ev = |p: &MeanPolicy, _k: u32| eval_columns(&env, p, 3);
    let opts = TrainOptions {
        threads,
        resume,
        stop_after_update: stop,
        ..TrainOptions::new(dir)
    };
    train_sac(&env, &spec.sac, 3, &opts, &mut ev).unwrap()
}

fn run_files(dir: &Path, cfg: &SacConfig) -> Vec<(String, Vec<u8>)> {
    let mut names = vec!["train.csv".to_string(), "checkpoints.csv".to_string()];
    for &k in &cfg.checkpoints {
        names.push(format!("ckpt-{k}.policy"));
    }
    names.push(format!("ckpt-{}.state", cfg.checkpoints.last().unwrap()));
    names
        .into_iter()
        .map(|n| {
            let b = std::fs::read(dir.join(&n)).unwrap_or_else(|e| panic!("{n}: {e}"));
            (n, b)
        })
        .collect()
}

fn assert_same(a: &[(String, Vec<u8>)], b: &[(String, Vec<u8>)], what: &str) {
    assert_eq!(a.len(), b.len());
    for ((n, x), (_, y)) in a.iter().zip(b) {
        assert!(x == y, "{what}: {n} differs");
    }
}

#[test]
fn ci_sac_runs_threads_and_resume_give_identical_bytes() {
    let spec = ci_spec();
    let cfg = &spec.sac;
    let t = Instant::now();
    let a = tempfile::tempdir().unwrap();
    let s = run_ci(&spec, a.path(), 1, false, None);
    eprintln!("ci-sac: one run {:.2} s", t.elapsed().as_secs_f64());
    assert!(s.complete && is_complete(a.path()));
    let fa = run_files(a.path(), cfg);
    let csv = String::from_utf8(fa[1].1.clone()).unwrap();
    assert!(csv.starts_with("checkpoint,env_steps,avg_reward,"), "{csv}");
    assert_eq!(csv.lines().count(), 9);
    let train = String::from_utf8(fa[0].1.clone()).unwrap();
    assert_eq!(train.lines().count(), 1 + 16);
    assert!(
        !train.contains("nan,nan"),
        "gradient steps ran every interval:\n{train}"
    );
    // Only the newest state file is kept (keep_states = 1).
    assert!(!checkpoint_path(a.path(), 140, "state").exists());

    let b = tempfile::tempdir().unwrap();
    run_ci(&spec, b.path(), 1, false, None);
    assert_same(&fa, &run_files(b.path(), cfg), "second run");

    let c = tempfile::tempdir().unwrap();
    run_ci(&spec, c.path(), 2, false, None);
    assert_same(&fa, &run_files(c.path(), cfg), "2 threads");

    // Killed at timestep 130 (between checkpoints 120 and 140, mid log interval 121..130 is
    // complete but 131.. is not), then resumed with 2 threads.
    let d = tempfile::tempdir().unwrap();
    let s = run_ci(&spec, d.path(), 1, false, Some(135));
    assert!(!s.complete && !is_complete(d.path()));
    assert!(
        checkpoint_path(d.path(), 120, "state").exists()
            && !checkpoint_path(d.path(), 140, "state").exists()
    );
    let s = run_ci(&spec, d.path(), 2, true, None);
    assert_eq!(
        (s.resumed_from, s.timesteps_run, s.complete),
        (Some(120), 40, true)
    );
    assert_same(&fa, &run_files(d.path(), cfg), "killed and resumed");

    // A complete run resumes as a no-op; a directory with a run is refused without --resume.
    let s = run_ci(&spec, d.path(), 1, true, None);
    assert_eq!((s.timesteps_run, s.complete), (0, true));
    let env = DuctFlight::new(&spec.flight());
    let err = train_sac(
        &env,
        cfg,
        3,
        &TrainOptions::new(d.path()),
        &mut |_: &MeanPolicy, _| vec![],
    );
    assert!(err.is_err());

    // The saved mean-action policy loads back as a plain (no scaler, no tanh) MeanPolicy.
    let p = MeanPolicy::load(&checkpoint_path(a.path(), 160, "policy")).unwrap();
    assert!(p.scaler.is_none() && !p.tanh);
    assert_eq!((p.obs_dim(), p.act_dim()), (20, 4));
}

/// The actor loss `mean(α·logπ − min(Q1, Q2)(s, a_π))` as a function of the actor's
/// parameters `[w, b, log σ]` (1-D linear actor), evaluated in f64 with the given critics.
fn actor_loss(
    p: [f64; 3],
    l: &SacLearner,
    b: &Batch,
    eps: &[f32],
    alpha: f64,
    squash: bool,
) -> f64 {
    let q = |net: &Mlp, s: f64, a: f64| {
        let w = net.params();
        w[0] as f64 * s + w[1] as f64 * a + w[2] as f64
    };
    let sd = p[2].exp();
    let mut tot = 0.0;
    for i in 0..3 {
        let s = b.obs[i] as f64;
        let mu = p[0] * s + p[1];
        let u = mu + sd * eps[i] as f64;
        let (a, mut lp) = (if squash { u.tanh() } else { u }, gauss_logp(u, mu, sd));
        if squash {
            lp -= (1.0 - a * a + 1e-6).ln();
        }
        tot += alpha * lp - q(&l.q1, s, a).min(q(&l.q2, s, a));
    }
    tot / 3.0
}

#[test]
fn actor_step_follows_the_finite_difference_gradient() {
    for squash in [false, true] {
        let cfg = SacConfig {
            tanh_squash: squash,
            ..tiny_cfg()
        };
        let mut l = tiny(cfg);
        let b = tiny_batch();
        let (e1, e2) = ([0.2f32, -1.0, 0.7], [-0.3f32, 0.8, 1.5]);
        let p0 = [
            l.actor.params()[0] as f64,
            l.actor.params()[1] as f64,
            l.log_std[0] as f64,
        ];
        let st = l.gradient_step_on(&b, &e1, &e2);
        // The critics the actor step used are the updated ones, unchanged by the actor step.
        let loss = actor_loss(p0, &l, &b, &e2, 0.2f32 as f64, squash);
        assert!(
            close(st.actor_loss, loss, 1e-5),
            "squash {squash}: {} vs {loss}",
            st.actor_loss
        );
        let p1 = [
            l.actor.params()[0] as f64,
            l.actor.params()[1] as f64,
            l.log_std[0] as f64,
        ];
        for k in 0..3 {
            let h = 1e-6;
            let (mut up, mut dn) = (p0, p0);
            up[k] += h;
            dn[k] -= h;
            let g = (actor_loss(up, &l, &b, &e2, 0.2f32 as f64, squash)
                - actor_loss(dn, &l, &b, &e2, 0.2f32 as f64, squash))
                / (2.0 * h);
            // Adam's first step is −lr·sign(g) for |g| ≫ ε.
            let step = p1[k] - p0[k];
            assert!(
                g.abs() > 1e-3 && (step + 1e-3 * g.signum()).abs() < 1e-6,
                "squash {squash}, param {k}: step {step}, finite-difference gradient {g}"
            );
        }
    }
}

/// `cargo test --release --test sac -- --ignored bench_sac --nocapture`: the `bench sac` table.
#[test]
#[ignore]
fn bench_sac() {
    let spec = std::path::Path::new("bench-spec/paper-sac.toml");
    ductbench::bench::sac::run_bench(spec, false, std::env::var_os("SAC_BENCH_QUICK").is_some())
        .unwrap();
}

/// `SAC_SPEC=bench-spec/quick-sac.toml SAC_OUT=/tmp/x cargo test --release --test sac --
/// --ignored train_spec --nocapture`: trains a spec on the duct env as `ductbench train` will
/// (seed `SAC_SEED`, default 1; 2 threads) and prints `checkpoints.csv`.
#[test]
#[ignore]
fn train_spec() {
    let spec = Spec::load(Path::new(&std::env::var("SAC_SPEC").expect("SAC_SPEC"))).unwrap();
    let out = std::env::var("SAC_OUT").expect("SAC_OUT");
    let seed: u64 = std::env::var("SAC_SEED").map_or(1, |s| s.parse().unwrap());
    let env = DuctFlight::new(&spec.flight());
    let mut ev = |p: &MeanPolicy, _k: u32| eval_columns(&env, p, seed);
    let opts = TrainOptions {
        threads: 2,
        resume: true,
        progress: true,
        ..TrainOptions::new(&out)
    };
    let t = Instant::now();
    train_sac(&env, &spec.sac, seed, &opts, &mut ev).unwrap();
    eprintln!(
        "{} trained in {:.1} s",
        spec.name,
        t.elapsed().as_secs_f64()
    );
    print!(
        "{}",
        std::fs::read_to_string(Path::new(&out).join("checkpoints.csv")).unwrap()
    );
}

/// As PPO's: a state whose stored train.csv has other columns (an older version's) is refused
/// on resume; the rows carry the spec hash given in the options and the crate version.
#[test]
fn resume_refuses_a_state_with_other_train_columns() {
    let spec = ci_spec();
    let k = spec.sac.checkpoints[1];
    let d = tempfile::tempdir().unwrap();
    let env = DuctFlight::new(&spec.flight());
    let opts = TrainOptions {
        stop_after_update: Some(k as u32 + 1),
        spec_hash: spec.hash(),
        ..TrainOptions::new(d.path())
    };
    let mut ev = |p: &MeanPolicy, _k: u32| eval_columns(&env, p, 3);
    train_sac(&env, &spec.sac, 3, &opts, &mut ev).unwrap();
    let train = std::fs::read_to_string(d.path().join("train.csv")).unwrap();
    let tail = format!(",{},{}", spec.hash(), env!("CARGO_PKG_VERSION"));
    assert!(train.lines().skip(1).all(|l| l.ends_with(&tail)), "{train}");
    let st = checkpoint_path(d.path(), k as u32, "state");
    common::rename_stored_train_column(&st);
    let opts = TrainOptions {
        resume: true,
        spec_hash: spec.hash(),
        ..TrainOptions::new(d.path())
    };
    let err = train_sac(&env, &spec.sac, 3, &opts, &mut ev)
        .expect_err("a state with other train.csv columns must be refused")
        .to_string();
    assert!(err.contains("other columns"), "{err}");
}

/// A replay that has wrapped is stored compactly (its actions and an env snapshot) and
/// re-derived on resume: killed after checkpoint 60 of a 37-row buffer and resumed on 2
/// threads, the run's files equal an uninterrupted run's; a state whose stored actions were
/// altered is refused by the env digest check.
#[test]
fn compact_states_of_a_wrapped_replay_resume_byte_identically() {
    let mut spec = ci_spec();
    spec.sac.buffer_size = 16 * 37;
    spec.sac.keep_states = 0;
    let cfg = spec.sac.clone();
    assert_eq!(cfg.buffer_rows(), 37);
    let a = tempfile::tempdir().unwrap();
    run_ci(&spec, a.path(), 1, false, None);
    let fa = run_files(a.path(), &cfg);
    for &k in &cfg.checkpoints {
        let b = std::fs::read(checkpoint_path(a.path(), k as u32, "state")).unwrap();
        let has = |m: &[u8]| b.windows(8).any(|w| w == m);
        assert!(
            has(b"DBSACRC1") && !has(b"DBSACRB1"),
            "ckpt-{k}.state stores its replay compactly"
        );
    }

    let d = tempfile::tempdir().unwrap();
    let s = run_ci(&spec, d.path(), 1, false, Some(75));
    assert!(!s.complete);
    let s = run_ci(&spec, d.path(), 2, true, None);
    assert_eq!((s.resumed_from, s.timesteps_run), (Some(60), 100));
    assert_same(
        &fa,
        &run_files(d.path(), &cfg),
        "resumed from a compact state",
    );

    // Flip the sign of the stored actions of one timestep (every env) in checkpoint 140's state.
    let e = tempfile::tempdir().unwrap();
    run_ci(&spec, e.path(), 1, false, Some(145));
    let st = checkpoint_path(e.path(), 140, "state");
    let mut bytes = std::fs::read(&st).unwrap();
    let at = bytes.windows(8).position(|w| w == b"DBSACRC1").unwrap();
    for i in 0..cfg.num_envs as usize * 4 {
        bytes[at + 8 + 6 * 8 + 8 + 4 * i + 3] ^= 0x80;
    }
    let body = bytes.len() - 8;
    let h = ductbench::base::hash::fnv1a64(&bytes[..body]);
    bytes[body..].copy_from_slice(&h.to_le_bytes());
    std::fs::write(&st, &bytes).unwrap();
    let env = DuctFlight::new(&spec.flight());
    let mut ev = |p: &MeanPolicy, _k: u32| eval_columns(&env, p, 3);
    let opts = TrainOptions {
        resume: true,
        ..TrainOptions::new(e.path())
    };
    let err = train_sac(&env, &spec.sac, 3, &opts, &mut ev)
        .expect_err("an altered compact state must be refused")
        .to_string();
    assert!(err.contains("digest differs"), "{err}");
}
