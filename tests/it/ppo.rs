//! PPO tests: hand-computed pieces, the loss gradient against finite differences, learning the
//! toy tasks, and the determinism / resume contract of the training driver.

use crate::common;
use common::toy::{eval_return, Balance, PointMass};
use ductbench::base::io::f6;
use ductbench::base::seed::{stream, Component};
use ductbench::env::batch::VecEnv;
use ductbench::env::{Env, EpisodeKey, Step};
use ductbench::learn::policy::{log_prob, MeanPolicy};
use ductbench::learn::ppo::algo::{gae, loss_and_grad, normalize_advantages, LossWorkspace};
use ductbench::learn::ppo::train::train_ppo;
use ductbench::learn::ppo::{KlAdaptiveLr, Minibatch, PpoConfig, PpoLearner};
use ductbench::learn::runfolder::{checkpoint_path, is_complete, TrainOptions};
use ductbench::learn::scaler::RunningStandardScaler;
use std::path::Path;
use std::time::Instant;

fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol
}

#[test]
fn running_scaler_matches_hand_computed_values() {
    let mut s = RunningStandardScaler::new(1);
    s.update(&[1.0, 2.0, 3.0]);
    // batch mean 2, unbiased var 1, n 3; prior mean 0, var 1, count 1:
    // tot 4, M2 = 1·1 + 1·3 + 2²·1·3/4 = 7, mean = 2·3/4 = 1.5, var = 7/4.
    assert_eq!((s.mean[0], s.var[0], s.count), (1.5, 1.75, 4.0));
    s.update(&[0.0, 0.0]);
    // m 0, v 0, n 2: delta −1.5, tot 6, M2 = 1.75·4 + 0 + 2.25·4·2/6 = 10, mean = 1.5 − 1.5·2/6.
    assert_eq!(s.mean[0], 1.0);
    assert!(close(s.var[0], 10.0 / 6.0, 1e-15));
    assert_eq!(s.count, 6.0);
    let mut out = [0.0f32; 3];
    s.normalize(&[3.0, 100.0, -100.0], &mut out);
    let sd = (10.0f32 / 6.0).sqrt();
    assert_eq!(out[0], (3.0 - 1.0) / (sd + 1e-8));
    assert_eq!(&out[1..], &[5.0, -5.0], "clamped to ±5");
    s.inverse(&[2.0, 10.0, -10.0], &mut out);
    assert_eq!(out[0], sd * 2.0 + 1.0);
    assert_eq!(
        &out[1..],
        &[sd * 5.0 + 1.0, sd * -5.0 + 1.0],
        "input clamped to ±5 first"
    );
    // Two features are independent.
    let mut s2 = RunningStandardScaler::new(2);
    s2.update(&[1.0, 10.0, 2.0, 10.0, 3.0, 10.0]);
    assert_eq!((s2.mean[0], s2.var[0]), (1.5, 1.75));
    assert_eq!(s2.mean[1], 7.5);
    assert!(close(
        s2.var[1],
        (1.0 + 0.0 + 100.0 * 3.0 / 4.0) / 4.0,
        1e-12
    ));
}

#[test]
fn kl_adaptive_lr_matches_skrl() {
    let s = KlAdaptiveLr::from_config(&PpoConfig::default());
    assert_eq!(
        (s.kl_threshold, s.min_lr, s.max_lr, s.kl_factor, s.lr_factor),
        (0.01, 1e-6, 1e-2, 2.0, 1.5)
    );
    assert_eq!(s.step(1e-3, 0.03), 1e-3 / 1.5);
    assert_eq!(s.step(1e-3, 0.004), 1e-3 * 1.5);
    assert_eq!(s.step(1e-3, 0.01), 1e-3);
    assert_eq!(s.step(1e-3, 0.02), 1e-3, "strict: kl == 2·thr keeps lr");
    assert_eq!(s.step(1e-3, 0.005), 1e-3, "strict: kl == thr/2 keeps lr");
    assert_eq!(s.step(9e-3, 0.0), 1e-2, "capped at max_lr");
    assert_eq!(s.step(1.2e-6, 1.0), 1e-6, "floored at min_lr");
}

#[test]
fn gae_matches_hand_computed_values() {
    let (r, v) = ([1.0, 2.0, 3.0], [0.5f32, 1.0, 1.5]);
    // No done: a2 = 3 − 1.5 + 0.9·2 = 3.3; a1 = 1 + 0.9·(1.5 + 0.8·3.3) = 4.726;
    // a0 = 0.5 + 0.9·(1 + 0.8·4.726) = 4.80272.
    let (a, ret) = gae(&r, &v, &[false; 3], &[2.0], 0.9, 0.8);
    for (x, y) in a.iter().zip([4.80272, 4.726, 3.3]) {
        assert!(close(*x, y, 1e-12), "{a:?}");
    }
    assert!(close(ret[0], 4.80272 + 0.5, 1e-12));
    // Done at step 1 (terminated and truncated alike in skrl 1.4.x): a1 = 2 − 1 = 1;
    // a0 = 0.5 + 0.9·(1 + 0.8·1) = 2.12.
    let (a, _) = gae(&r, &v, &[false, true, false], &[2.0], 0.9, 0.8);
    for (x, y) in a.iter().zip([2.12, 1.0, 3.3]) {
        assert!(close(*x, y, 1e-12), "{a:?}");
    }
    // Two envs interleaved time-major: env 1 terminates at step 0.
    let (a, _) = gae(
        &[1.0, 5.0, 1.0, 5.0],
        &[0.0, 0.0, 0.0, 0.0],
        &[false, true, false, false],
        &[0.0, 10.0],
        0.5,
        1.0,
    );
    assert_eq!(a, vec![1.5, 5.0, 1.0, 10.0]);
    // Advantage normalisation: mean 0, unbiased std 1.
    let n = normalize_advantages(&[1.0, 2.0, 3.0]);
    assert_eq!(
        n,
        vec![-1.0 / (1.0 + 1e-8) as f32, 0.0, 1.0 / (1.0 + 1e-8) as f32]
    );
}

/// Reward 1 per step, never terminates, truncated every 2 steps; the observation is constant
/// except at the final step of an episode.
#[derive(Clone)]
struct Clock;
impl Env for Clock {
    type State = u32;
    fn obs_dim(&self) -> usize {
        1
    }
    fn act_dim(&self) -> usize {
        1
    }
    fn reset(&self, _: &EpisodeKey) -> u32 {
        0
    }
    fn observe(&self, s: &u32, obs: &mut [f32]) {
        obs[0] = *s as f32;
    }
    fn step(&self, s: &u32, _: &[f32]) -> (u32, Step) {
        (
            s + 1,
            Step {
                reward: 1.0,
                terminated: false,
                truncated: s + 1 == 2,
            },
        )
    }
}

#[test]
fn time_limit_bootstrap_adds_discounted_final_value() {
    for boot in [false, true] {
        let cfg = PpoConfig {
            num_envs: 2,
            rollout_steps: 4,
            updates: 1,
            checkpoints: vec![1],
            hidden: vec![4],
            time_limit_bootstrap: boot,
            gamma: 0.9,
            ..PpoConfig::default()
        };
        let mut l = PpoLearner::new(&cfg, 1, 1, 7);
        let mut venv = VecEnv::new(&Clock, 2, 7, 1);
        let ro = l.collect(&mut venv);
        // The value of the final observation (s = 2), as the learner computes values.
        let x = l.normalize_obs(&[2.0]);
        let v_final = l.values_of(&x)[0] as f64;
        let trunc = [false, false, true, true, false, false, true, true];
        for (k, &t) in trunc.iter().enumerate() {
            assert_eq!(ro.dones[k], t);
            let want = if t && boot { 1.0 + 0.9 * v_final } else { 1.0 };
            assert_eq!(ro.rewards[k], want, "row {k}, bootstrap {boot}");
        }
        assert_eq!(ro.episodes, 4);
        assert_eq!(ro.return_sum, 8.0);
        // Truncation stops GAE like termination.
        let (a, _) = gae(
            &ro.rewards,
            &ro.values,
            &ro.dones,
            &ro.last_values,
            0.9,
            0.95,
        );
        assert!(close(a[2], ro.rewards[2] - ro.values[2] as f64, 1e-12));
    }
}

fn fd_check(cfg: &PpoConfig) {
    let (od, ad, b) = (3usize, 2usize, 24usize);
    let l = PpoLearner::new(cfg, od, ad, 11);
    let mut s = stream(3, Component::Test, 0, 0);
    let obs: Vec<f32> = (0..b * od).map(|_| s.range_f32(-2.0, 2.0)).collect();
    let actions: Vec<f32> = (0..b * ad).map(|_| s.range_f32(-1.5, 1.5)).collect();
    let adv: Vec<f32> = (0..b).map(|_| s.range_f32(-2.0, 2.0)).collect();
    let ret: Vec<f32> = (0..b).map(|_| s.range_f32(-1.0, 1.0)).collect();
    // Old log-probs: the current ones shifted so ratios sit inside and outside [0.8, 1.2], away
    // from the kinks; old values shifted inside and outside the value clip.
    let (pa, pl, pc) = l.layout.split(&l.params);
    let mut ws = ductbench::nn::shape::ShapeWorkspace::default();
    let mean = l.actor.forward(pa, &obs, &mut ws).to_vec();
    let ls: Vec<f64> = pl.iter().map(|&x| x as f64).collect();
    let mut logp = vec![0.0; b];
    log_prob(&mean, &ls, &actions, &mut logp);
    let shifts = [-0.5, -0.1, 0.05, 0.12, 0.4];
    let logp_old: Vec<f64> = logp
        .iter()
        .enumerate()
        .map(|(i, &x)| x + shifts[i % 5])
        .collect();
    let v = l.critic.forward(pc, &obs, &mut ws).to_vec();
    let vshift = [0.05f32, -0.6, 0.5, -0.03];
    let values_old: Vec<f32> = v
        .iter()
        .enumerate()
        .map(|(i, &x)| x + vshift[i % 4])
        .collect();
    let mb = Minibatch {
        obs: &obs,
        actions: &actions,
        logp_old: &logp_old,
        advantages: &adv,
        returns: &ret,
        values_old: &values_old,
    };
    let mut lw = LossWorkspace::default();
    let mut grad = vec![0.0f32; l.layout.len()];
    let parts = loss_and_grad(
        cfg, &l.actor, &l.critic, &l.layout, &l.params, &mb, &mut grad, &mut lw,
    );
    assert!(parts.policy.is_finite() && parts.value > 0.0);
    let mut scratch = vec![0.0f32; l.layout.len()];
    let h = 2e-3f32;
    let mut worst = 0.0f64;
    for i in 0..l.params.len() {
        let mut p = l.params.clone();
        p[i] = l.params[i] + h;
        let up = loss_and_grad(
            cfg,
            &l.actor,
            &l.critic,
            &l.layout,
            &p,
            &mb,
            &mut scratch,
            &mut lw,
        )
        .total();
        p[i] = l.params[i] - h;
        let dn = loss_and_grad(
            cfg,
            &l.actor,
            &l.critic,
            &l.layout,
            &p,
            &mb,
            &mut scratch,
            &mut lw,
        )
        .total();
        let step = (l.params[i] + h) as f64 - (l.params[i] - h) as f64;
        let fd = (up - dn) / step;
        let an = grad[i] as f64;
        let err = (fd - an).abs() / (1e-3 + an.abs());
        worst = worst.max(err);
        assert!(
            (fd - an).abs() <= 2e-3 + 2e-2 * an.abs(),
            "param {i}: analytic {an} vs finite difference {fd}"
        );
    }
    eprintln!(
        "finite differences: worst relative error {worst:.2e} over {} params",
        l.params.len()
    );
}

#[test]
fn loss_gradient_matches_central_finite_differences() {
    let base = PpoConfig {
        hidden: vec![5, 4],
        ..PpoConfig::default()
    };
    fd_check(&base);
    fd_check(&PpoConfig {
        clip_predicted_values: true,
        entropy_loss_scale: 0.05,
        value_loss_scale: 0.7,
        ..base
    });
}

fn toy_cfg(updates: u32) -> PpoConfig {
    PpoConfig {
        num_envs: 32,
        rollout_steps: 64,
        updates,
        checkpoints: vec![updates],
        hidden: vec![32, 32],
        learning_epochs: 8,
        mini_batches: 4,
        ..PpoConfig::default()
    }
}

fn learn_toy<E: Env>(env: &E, cfg: &PpoConfig, max_steps: u64) -> (f64, f64, f64) {
    let dir = tempfile::tempdir().unwrap();
    let seed = 1;
    let p0 = PpoLearner::new(cfg, env.obs_dim(), env.act_dim(), seed).mean_policy();
    let before = eval_return(env, &p0, seed, 32, max_steps);
    let t = Instant::now();
    let mut after = f64::NAN;
    let mut ev = |p: &MeanPolicy, _u: u32| {
        after = eval_return(env, p, seed, 32, max_steps);
        vec![("eval_return".to_string(), f6(after))]
    };
    train_ppo(env, cfg, seed, &TrainOptions::new(dir.path()), &mut ev).unwrap();
    if std::env::var_os("PPO_TEST_DEBUG").is_some() {
        eprintln!(
            "{}",
            std::fs::read_to_string(dir.path().join("train.csv")).unwrap()
        );
    }
    (before, after, t.elapsed().as_secs_f64())
}

#[test]
fn learns_point_mass() {
    let (before, after, secs) = learn_toy(
        &PointMass::default(),
        &PpoConfig {
            time_limit_bootstrap: true,
            ..toy_cfg(40)
        },
        50,
    );
    eprintln!("point mass: eval return {before:.2} -> {after:.2} (max 50; a tuned PD controller gets 49.0) in {secs:.2} s");
    assert!(
        after > 48.0,
        "point mass return {after} (untrained {before})"
    );
}

#[test]
fn learns_balance() {
    let (before, after, secs) = learn_toy(&Balance::default(), &toy_cfg(40), 200);
    eprintln!("balance: eval return {before:.2} -> {after:.2} (max 200) in {secs:.2} s");
    assert!(after > 190.0, "balance return {after} (untrained {before})");
}

fn tiny_cfg() -> PpoConfig {
    PpoConfig {
        num_envs: 6,
        rollout_steps: 16,
        updates: 7,
        checkpoints: vec![2, 3, 6, 7],
        hidden: vec![8, 8],
        learning_epochs: 3,
        mini_batches: 4,
        time_limit_bootstrap: true,
        ..PpoConfig::default()
    }
}

fn run_tiny(
    dir: &Path,
    cfg: &PpoConfig,
    threads: usize,
    resume: bool,
    stop: Option<u32>,
) -> ductbench::learn::ppo::train::TrainSummary {
    let env = PointMass::default();
    let mut ev = |p: &MeanPolicy, u: u32| {
        vec![
            ("update".to_string(), u.to_string()),
            (
                "eval_return".to_string(),
                f6(eval_return(&env, p, 5, 4, 50)),
            ),
        ]
    };
    let opts = TrainOptions {
        threads,
        resume,
        stop_after_update: stop,
        ..TrainOptions::new(dir)
    };
    train_ppo(&env, cfg, 5, &opts, &mut ev).unwrap()
}

fn run_files(dir: &Path, cfg: &PpoConfig) -> Vec<(String, Vec<u8>)> {
    let mut names = vec!["train.csv".to_string(), "checkpoints.csv".to_string()];
    for &k in &cfg.checkpoints {
        names.push(format!("ckpt-{k}.policy"));
        names.push(format!("ckpt-{k}.state"));
    }
    names
        .into_iter()
        .map(|n| {
            let b = std::fs::read(dir.join(&n)).unwrap_or_else(|e| panic!("{n}: {e}"));
            (n, b)
        })
        .collect()
}

fn assert_same(a: &[(String, Vec<u8>)], b: &[(String, Vec<u8>)], what: &str) {
    for ((n, x), (_, y)) in a.iter().zip(b) {
        assert!(x == y, "{what}: {n} differs");
    }
}

/// A damaged newest state (one byte flipped: its checksum fails) is skipped on resume: the run
/// continues from the previous checkpoint and ends with the uninterrupted run's bytes.
#[test]
fn resume_falls_back_past_a_damaged_newest_state() {
    let cfg = tiny_cfg();
    let a = tempfile::tempdir().unwrap();
    run_tiny(a.path(), &cfg, 1, false, None);
    let d = tempfile::tempdir().unwrap();
    run_tiny(d.path(), &cfg, 1, false, Some(5));
    let st = checkpoint_path(d.path(), 3, "state");
    let mut bytes = std::fs::read(&st).unwrap();
    let mid = bytes.len() / 2;
    bytes[mid] ^= 0x10;
    std::fs::write(&st, &bytes).unwrap();
    let s = run_tiny(d.path(), &cfg, 1, true, None);
    assert_eq!((s.resumed_from, s.complete), (Some(2), true));
    assert_same(
        &run_files(a.path(), &cfg),
        &run_files(d.path(), &cfg),
        "resumed past a damaged state",
    );
}

#[test]
fn identical_runs_threads_and_resume_give_identical_bytes() {
    let cfg = tiny_cfg();
    let a = tempfile::tempdir().unwrap();
    let s = run_tiny(a.path(), &cfg, 1, false, None);
    assert!(s.complete && is_complete(a.path()));
    let fa = run_files(a.path(), &cfg);
    let csv = String::from_utf8(fa[1].1.clone()).unwrap();
    assert!(
        csv.starts_with("checkpoint,env_steps,update,eval_return\n2,192,2,"),
        "{csv}"
    );
    assert_eq!(csv.lines().count(), 5);
    let train = String::from_utf8(fa[0].1.clone()).unwrap();
    assert_eq!(train.lines().count(), 8);

    let b = tempfile::tempdir().unwrap();
    run_tiny(b.path(), &cfg, 1, false, None);
    assert_same(&fa, &run_files(b.path(), &cfg), "second run");

    let c = tempfile::tempdir().unwrap();
    run_tiny(c.path(), &cfg, 2, false, None);
    assert_same(&fa, &run_files(c.path(), &cfg), "2 threads");

    // Killed after update 5 (between checkpoints 3 and 6), then resumed (with 3 threads).
    let d = tempfile::tempdir().unwrap();
    let s = run_tiny(d.path(), &cfg, 1, false, Some(5));
    assert!(!s.complete && !is_complete(d.path()));
    assert!(
        checkpoint_path(d.path(), 3, "state").exists()
            && !checkpoint_path(d.path(), 6, "state").exists()
    );
    let s = run_tiny(d.path(), &cfg, 3, true, None);
    assert_eq!(
        (s.resumed_from, s.updates_run, s.complete),
        (Some(3), 4, true)
    );
    assert_same(&fa, &run_files(d.path(), &cfg), "killed and resumed");
    let timing = std::fs::read_to_string(d.path().join("timing.csv")).unwrap();
    let updates: Vec<&str> = timing
        .lines()
        .skip(1)
        .map(|l| l.split(',').next().unwrap())
        .collect();
    assert_eq!(
        updates,
        ["1", "2", "3", "4", "5", "6", "7"],
        "timing rows after the checkpoint are dropped on resume"
    );

    // A complete run resumes as a no-op; a directory with a run is refused without --resume.
    let s = run_tiny(d.path(), &cfg, 1, true, None);
    assert_eq!((s.updates_run, s.complete), (0, true));
    let env = PointMass::default();
    let err = train_ppo(
        &env,
        &cfg,
        5,
        &TrainOptions::new(d.path()),
        &mut |_: &MeanPolicy, _| vec![],
    );
    assert!(err.is_err());

    // The saved mean-action policy loads back and acts as the learner did.
    let p = MeanPolicy::load(&checkpoint_path(a.path(), 7, "policy")).unwrap();
    let mut out = [0.0f32; 2];
    p.act(&[0.3, -0.2, 1.0, 0.5], &mut out);
    assert!(out.iter().all(|x| x.is_finite()));
    assert_eq!(
        p.to_bytes(),
        std::fs::read(checkpoint_path(a.path(), 7, "policy")).unwrap()
    );
}

#[test]
fn shuffle_and_early_stop_are_deterministic_and_change_results() {
    let cfg = PpoConfig {
        shuffle: true,
        kl_early_stop: 0.05,
        ..tiny_cfg()
    };
    let a = tempfile::tempdir().unwrap();
    run_tiny(a.path(), &cfg, 1, false, None);
    let b = tempfile::tempdir().unwrap();
    run_tiny(b.path(), &cfg, 2, false, None);
    assert_same(
        &run_files(a.path(), &cfg),
        &run_files(b.path(), &cfg),
        "shuffled",
    );
    let c = tempfile::tempdir().unwrap();
    run_tiny(c.path(), &tiny_cfg(), 1, false, None);
    assert_ne!(
        std::fs::read(a.path().join("train.csv")).unwrap(),
        std::fs::read(c.path().join("train.csv")).unwrap()
    );
}

/// The loss runs over a minibatch in chunks; the chunk size must not change a byte of the
/// gradient or the loss terms (the weight-gradient blocks stay aligned, sums carry over).
#[test]
fn loss_chunking_does_not_change_bytes() {
    let cfg = PpoConfig {
        hidden: vec![32, 16],
        ..PpoConfig::default()
    };
    let (od, ad, b) = (5usize, 3usize, 1300usize);
    let l = PpoLearner::new(&cfg, od, ad, 5);
    let mut s = stream(9, Component::Test, 0, 1);
    let mut v = |n: usize, a: f32| (0..n).map(|_| s.range_f32(-a, a)).collect::<Vec<f32>>();
    let (obs, actions, adv, ret, values_old) = (
        v(b * od, 2.0),
        v(b * ad, 1.5),
        v(b, 2.0),
        v(b, 1.0),
        v(b, 1.0),
    );
    let logp_old: Vec<f64> = v(b, 1.0).iter().map(|&x| x as f64 - 3.0).collect();
    let mb = Minibatch {
        obs: &obs,
        actions: &actions,
        logp_old: &logp_old,
        advantages: &adv,
        returns: &ret,
        values_old: &values_old,
    };
    let run = |ws: &mut LossWorkspace| {
        let mut grad = vec![0.0f32; l.layout.len()];
        let parts = loss_and_grad(
            &cfg, &l.actor, &l.critic, &l.layout, &l.params, &mb, &mut grad, ws,
        );
        (
            parts,
            grad.iter().map(|g| g.to_bits()).collect::<Vec<u32>>(),
        )
    };
    let (p_one, g_one) = run(&mut LossWorkspace::with_chunk_rows(4096));
    for chunk in [256, 512, 1280] {
        let (p, g) = run(&mut LossWorkspace::with_chunk_rows(chunk));
        assert_eq!(g, g_one, "gradient bytes differ with chunk {chunk}");
        assert_eq!(p, p_one, "loss terms differ with chunk {chunk}");
    }
    assert!(
        g_one.iter().any(|&g| g != 0),
        "the gradient must not be all zero"
    );
}

/// A run folder whose stored train.csv has other columns (as one written by an older
/// version without the provenance columns) is refused on resume with a message, instead of
/// continuing a file under a header that no longer matches its rows. Also: every row carries
/// the spec hash given in the options and the crate version.
#[test]
fn resume_refuses_a_state_with_other_train_columns() {
    let cfg = tiny_cfg();
    let d = tempfile::tempdir().unwrap();
    run_tiny(d.path(), &cfg, 1, false, Some(5));
    let train = std::fs::read_to_string(d.path().join("train.csv")).unwrap();
    let tail = format!(",none,{}", env!("CARGO_PKG_VERSION"));
    assert!(train
        .lines()
        .next()
        .unwrap()
        .ends_with(",spec_hash,crate_version"));
    assert!(train.lines().skip(1).all(|l| l.ends_with(&tail)), "{train}");
    let st = checkpoint_path(d.path(), 3, "state");
    common::rename_stored_train_column(&st);
    let env = PointMass::default();
    let opts = TrainOptions {
        resume: true,
        ..TrainOptions::new(d.path())
    };
    let err = train_ppo(&env, &cfg, 5, &opts, &mut |_: &MeanPolicy, _| vec![])
        .expect_err("a state with other train.csv columns must be refused")
        .to_string();
    assert!(err.contains("other columns"), "{err}");
}
