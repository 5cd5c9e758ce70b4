//! The duct-flight env: a Gymnasium-style checker, each reward term on hand-made states,
//! termination and truncation, and batch determinism across thread counts.

use ductbench::base::math::{Quat, Vec3};
use ductbench::env::batch::VecEnv;
use ductbench::env::{Env, EpisodeKey};
use ductbench::experiment::spec::Spec;
use ductbench::flight::{DuctFlight, Event, FlightState, Violation, OBS_DIM, TERM_NAMES};
use std::path::Path;

fn env_with(extra: &str) -> DuctFlight {
    let spec = Spec::from_toml(&format!("name = \"t\"\n{extra}"), Path::new("t.toml")).unwrap();
    DuctFlight::new(&spec.flight())
}

/// Exact hover: g = 9.8 matches ω_hover, so a = 0 holds altitude.
const EXACT_HOVER: &str = "[vehicle]\ngravity_m_s2 = 9.8\n";

#[test]
fn env_checker_reset_step_determinism_obs_and_flags() {
    let env = env_with("");
    assert_eq!((env.obs_dim(), env.act_dim()), (20, 4));
    let key = EpisodeKey::train(5, 3, 2);
    let (a, b) = (env.reset(&key), env.reset(&key));
    let (mut oa, mut ob) = ([0f32; OBS_DIM], [0f32; OBS_DIM]);
    env.observe(&a, &mut oa);
    env.observe(&b, &mut ob);
    assert_eq!(oa, ob);
    assert!(oa.iter().all(|x| x.is_finite()));
    let other = env.reset(&EpisodeKey::train(5, 3, 3));
    assert_ne!(
        env.duct(&a).waypoints(),
        env.duct(&other).waypoints(),
        "next episode, new duct"
    );
    let mut s = a.clone();
    let mut t = b.clone();
    for k in 0..3000 {
        let act = [((k % 7) as f32 - 3.0) / 3.0, 0.3, -0.2, 0.1];
        let (s2, st) = env.step(&s, &act);
        let (t2, tt) = env.step(&t, &act);
        assert_eq!(st, tt);
        assert!(!(st.terminated && st.truncated));
        env.observe(&s2, &mut oa);
        assert!(oa.iter().all(|x| x.is_finite()));
        if st.terminated || st.truncated {
            break;
        }
        s = s2;
        t = t2;
    }
}

#[test]
fn flying_down_the_centerline_at_target_speed_scores_each_term_as_expected() {
    let env = env_with(EXACT_HOVER);
    let mut s = env.reset(&EpisodeKey::eval(11, 0));
    let seg = env.duct(&s).segments()[0];
    s.dynamics.v = seg.dir * 1.0;
    let (next, info) = env.step_info(&s, &[0.0; 4]);
    let w = &env.spec().reward;
    let t = info.terms;
    assert!(
        (t[0] - w.progress * 0.01).abs() < 1e-12,
        "progress {}",
        t[0]
    );
    assert!(t[1].abs() < 1e-12, "deviation {}", t[1]);
    assert!((t[2] - w.velocity).abs() < 1e-12, "velocity {}", t[2]);
    assert!((t[3] - w.orientation).abs() < 1e-12, "orientation {}", t[3]);
    assert_eq!((t[4], t[5], t[6], t[7], t[8]), (0.0, 0.0, 0.0, 0.0, 0.0));
    assert_eq!(info.step.reward, t.iter().sum::<f64>());
    assert_eq!(info.event, Event::None);
    assert!((next.dynamics.p - (s.dynamics.p + seg.dir * 0.01)).norm() < 1e-12);
    assert_eq!(TERM_NAMES.len(), t.len());
}

#[test]
fn deviation_angular_and_smoothness_terms_match_their_formulas() {
    let env = env_with(EXACT_HOVER);
    let mut s = env.reset(&EpisodeKey::eval(11, 0));
    let seg = env.duct(&s).segments()[0];
    s.dynamics.p += seg.u * 0.1;
    s.dynamics.w = Vec3::new(0.0, 0.0, 2.0);
    s.prev_action = [0.5, 0.0, 0.0, 0.0];
    let a = [-0.5, 0.0, 0.0, 0.0];
    let (next, info) = env.step_info(&s, &a);
    let w = &env.spec().reward;
    assert!((info.terms[1] + w.deviation * info.deviation_m / 0.5).abs() < 1e-12);
    assert!(
        (info.deviation_m - 0.1).abs() < 2e-3,
        "{}",
        info.deviation_m
    );
    assert_eq!(info.terms[4], -w.angular * next.dynamics.w.norm2());
    assert!((info.terms[5] + w.smoothness * 1.0).abs() < 1e-12);
}

#[test]
fn a_drone_pushed_into_a_wall_is_terminated_with_the_crash_penalty() {
    let env = env_with("");
    let mut s = env.reset(&EpisodeKey::eval(3, 1));
    let seg = env.duct(&s).segments()[0];
    s.dynamics.v = seg.u * 3.0;
    let mut last = None;
    for _ in 0..100 {
        let (n, info) = env.step_info(&s, &[0.0; 4]);
        if info.step.terminated || info.step.truncated {
            last = Some(info);
            break;
        }
        s = n;
    }
    let info = last.expect("ended");
    assert_eq!(info.event, Event::Collision);
    assert!(info.step.terminated && !info.step.truncated);
    assert_eq!(info.terms[8], -env.spec().reward.crash);
}

#[test]
fn a_drone_held_at_hover_times_out_without_crash_penalty() {
    let env = env_with(&format!("{EXACT_HOVER}[env]\nepisode_steps = 50\n"));
    let mut s = env.reset(&EpisodeKey::eval(3, 1));
    for k in 1..=50 {
        let (n, info) = env.step_info(&s, &[0.0; 4]);
        assert_eq!(info.step.truncated, k == 50);
        assert!(!info.step.terminated);
        assert_eq!(info.terms[8], 0.0);
        if k == 50 {
            assert_eq!(info.event, Event::Timeout);
        }
        s = n;
    }
}

#[test]
fn reaching_the_last_waypoint_finishes_with_the_bonus() {
    let env = env_with(EXACT_HOVER);
    let mut s = env.reset(&EpisodeKey::eval(3, 2));
    let d = env.duct(&s).clone();
    let last = d.segments().len() - 1;
    let seg = d.segments()[last];
    s.target = last as u32;
    s.dynamics.p = seg.end - seg.dir * 0.3;
    s.dynamics.q = Quat::from_axis_angle(Vec3::Z, libm::atan2(seg.dir.y, seg.dir.x));
    let (n, info) = env.step_info(&s, &[0.0; 4]);
    assert_eq!(info.event, Event::Finish);
    assert!(info.step.terminated);
    assert_eq!((info.terms[6], info.terms[7]), (22.0, 50.0));
    assert_eq!(n.waypoints_passed(), d.segments().len() as u32);
}

#[test]
fn passing_a_waypoint_advances_the_target_once() {
    let env = env_with(EXACT_HOVER);
    let mut s = env.reset(&EpisodeKey::eval(3, 2));
    let seg = env.duct(&s).segments()[0];
    s.dynamics.p = seg.end - seg.dir * 0.5;
    let (n, info) = env.step_info(&s, &[0.0; 4]);
    assert_eq!(
        (info.event, n.target, info.terms[6]),
        (Event::Waypoint, 1, 22.0)
    );
    let (_, info2) = env.step_info(&n, &[0.0; 4]);
    assert_eq!(
        info2.terms[6], 0.0,
        "the next target is a whole segment away"
    );
}

#[test]
fn tilt_beyond_90_degrees_and_leaving_through_the_entrance_are_violations() {
    let env = env_with("");
    let mut s = env.reset(&EpisodeKey::eval(3, 2));
    s.dynamics.q = Quat::from_axis_angle(Vec3::X, 2.0);
    let (_, info) = env.step_info(&s, &[0.0; 4]);
    assert_eq!(info.event, Event::Violation(Violation::Tilt));
    assert_eq!(info.event.as_str(), "violation:tilt");
    assert_eq!(info.terms[8], -17.0);
    let mut s = env.reset(&EpisodeKey::eval(3, 2));
    let seg = env.duct(&s).segments()[0];
    s.dynamics.p = seg.start - seg.dir * 0.05;
    s.dynamics.v = -seg.dir * 1.0;
    let (_, info) = env.step_info(&s, &[0.0; 4]);
    assert_eq!(info.event, Event::Violation(Violation::Entrance));
    let mut s = env.reset(&EpisodeKey::eval(3, 2));
    s.dynamics.v = Vec3::new(f64::NAN, 0.0, 0.0);
    let (_, info) = env.step_info(&s, &[0.0; 4]);
    assert_eq!(info.event, Event::Violation(Violation::NonFinite));
    assert!(info.step.reward.is_finite());
}

/// The no-progress violation on: 1.0 s window, 0.2 m, 0.5 s grace.
const STALL: &str =
    "no_progress_window_s = 1.0\nno_progress_min_m = 0.2\nno_progress_grace_s = 0.5\n";

#[test]
fn a_hovering_drone_stalls_right_after_the_grace_and_a_flying_one_does_not() {
    let env = env_with(&format!("{EXACT_HOVER}[env]\n{STALL}"));
    let mut s = env.reset(&EpisodeKey::eval(3, 1));
    assert_eq!(s.arc_ring.len(), 100);
    for k in 1..=51 {
        let (n, info) = env.step_info(&s, &[0.0; 4]);
        // Not checked in the first 0.5 s (50 steps); hovering gains nothing along the duct.
        assert_eq!(info.step.terminated, k == 51, "step {k}");
        if k == 51 {
            assert_eq!(info.event, Event::Violation(Violation::Stall));
            assert_eq!(info.event.as_str(), "violation:stall");
            assert_eq!(info.terms[8], -17.0);
        }
        s = n;
    }
    // The same start moving at 1 m/s along segment 1 gains 1 m per second: no stall before
    // it leaves the first segment's straight.
    let env = env_with(&format!(
        "{EXACT_HOVER}[env]\n{STALL}start_speed_m_s = 1.0\n"
    ));
    let mut s = env.reset(&EpisodeKey::eval(3, 1));
    let seg = env.duct(&s).segments()[0];
    assert_eq!(s.dynamics.v, seg.dir * 1.0);
    for _ in 0..150 {
        let (n, info) = env.step_info(&s, &[0.0; 4]);
        if info.step.terminated {
            assert_ne!(info.event, Event::Violation(Violation::Stall));
            break;
        }
        s = n;
    }
}

#[test]
fn stepping_in_place_and_by_value_keep_the_same_arc_ring() {
    let env = env_with(&format!("[env]\n{STALL}start_speed_m_s = 0.5\n"));
    let mut a = env.reset(&EpisodeKey::train(9, 0, 0));
    let mut b = a.clone();
    for k in 0..130 {
        let act = [0.1, -0.05, 0.02, ((k % 5) as f32 - 2.0) / 40.0];
        let (n, ia) = env.step_info(&a, &act);
        let ib = env.step_info_mut(&mut b, &act);
        assert_eq!(ia, ib);
        assert_eq!(n.arc_ring, b.arc_ring);
        a = n;
        if ia.step.terminated || ia.step.truncated {
            break;
        }
    }
}

#[test]
fn the_velocity_heading_pays_level_only_at_rest_and_heading_along_the_velocity() {
    // At rest, facing the waypoint: toward_waypoint pays the full 10, velocity only the
    // level half (d_h = 0 below 0.1 m/s).
    let t = env_with(EXACT_HOVER);
    let v = env_with(&format!("{EXACT_HOVER}[env]\nheading = \"velocity\"\n"));
    let s = t.reset(&EpisodeKey::eval(3, 1));
    let (_, it) = t.step_info(&s, &[0.0; 4]);
    let (_, iv) = v.step_info(&s, &[0.0; 4]);
    assert!((it.terms[3] - 10.0).abs() < 1e-9, "{}", it.terms[3]);
    assert!((iv.terms[3] - 5.0).abs() < 1e-9, "{}", iv.terms[3]);
    // Moving sideways (body y) at 1 m/s: the velocity heading is perpendicular to the nose.
    let mut s2 = s.clone();
    s2.dynamics.v = s.dynamics.q.rotate(Vec3::new(0.0, 1.0, 0.0));
    let (_, iv2) = v.step_info(&s2, &[0.0; 4]);
    assert!((iv2.terms[3] - 5.0).abs() < 1e-6, "{}", iv2.terms[3]);
    // Moving along the nose: full alignment again.
    s2.dynamics.v = s.dynamics.q.rotate(Vec3::new(1.0, 0.0, 0.0));
    let (_, iv3) = v.step_info(&s2, &[0.0; 4]);
    assert!((iv3.terms[3] - 10.0).abs() < 1e-6, "{}", iv3.terms[3]);
}

fn run_batch(
    env: &DuctFlight,
    n: usize,
    threads: usize,
    steps: usize,
) -> (Vec<f32>, Vec<u64>, Vec<f64>) {
    let mut v = VecEnv::new(env, n, 77, threads);
    let mut rewards = Vec::new();
    for k in 0..steps {
        let act: Vec<f32> = (0..n * 4)
            .map(|i| (((i * 31 + k * 17) % 200) as f32 / 100.0) - 1.0)
            .collect();
        v.step(&act);
        rewards.extend(v.steps().iter().map(|s| s.reward));
    }
    (v.obs().to_vec(), v.episodes().to_vec(), rewards)
}

#[test]
fn batch_env_is_identical_for_1_2_and_3_threads_and_for_single_envs() {
    let env = env_with("");
    let (n, steps) = (37, 300);
    let one = run_batch(&env, n, 1, steps);
    assert_eq!(one, run_batch(&env, n, 2, steps));
    assert_eq!(one, run_batch(&env, n, 3, steps));
    assert!(one.1.iter().any(|&e| e > 0), "some envs auto-reset");
    // Sequential single envs, each replaying its own episodes.
    let mut obs = vec![0f32; n * OBS_DIM];
    for i in 0..n {
        let mut ep = 0;
        let mut s: FlightState = env.reset(&EpisodeKey::train(77, i as u32, 0));
        for k in 0..steps {
            let act: Vec<f32> = (i * 4..i * 4 + 4)
                .map(|j| (((j * 31 + k * 17) % 200) as f32 / 100.0) - 1.0)
                .collect();
            let (nx, st) = env.step(&s, &act);
            assert_eq!(st.reward, one.2[k * n + i]);
            if st.terminated || st.truncated {
                ep += 1;
                s = env.reset(&EpisodeKey::train(77, i as u32, ep));
            } else {
                s = nx;
            }
        }
        env.observe(&s, &mut obs[i * OBS_DIM..(i + 1) * OBS_DIM]);
        assert_eq!(ep, one.1[i]);
    }
    assert_eq!(obs, one.0);
}

/// `[perturb]`: observation noise is a function of (episode, step) alone, in its own stream;
/// it adds σ·N(0, 1) per block and is absent at σ = 0; with one step of latency the rotors run
/// the previous action (zeros first) while the reward's smoothness term still sees the new one.
#[test]
fn observation_noise_is_addressed_by_episode_and_step_and_latency_delays_the_rotors() {
    let clean = env_with("");
    let noisy = env_with("[perturb]\nobservation_noise_std = [0.1, 0.0, 0.0, 0.0, 0.0, 0.0]\n");
    let key = EpisodeKey::eval(9, 4);
    let s = clean.reset(&key);
    let obs = |e: &DuctFlight, s: &FlightState| {
        let mut o = [0f32; OBS_DIM];
        e.observe(s, &mut o);
        o
    };
    let (c, n1, n2) = (obs(&clean, &s), obs(&noisy, &s), obs(&noisy, &s));
    assert_eq!(n1, n2, "same episode and step, same noise");
    assert!((0..3).all(|i| n1[i] != c[i]), "p_rel is noisy");
    assert_eq!(n1[3..], c[3..], "σ = 0 blocks are untouched");
    let d: Vec<f64> = (0..3).map(|i| (n1[i] - c[i]) as f64).collect();
    assert!(d.iter().all(|x| x.abs() < 0.6), "{d:?}");
    // The next step draws other noise; another episode at the same step too.
    let (s1, _) = noisy.step(&s, &[0.0; 4]);
    let (c1, m1) = (obs(&clean, &s1), obs(&noisy, &s1));
    assert_ne!(
        (0..3).map(|i| m1[i] - c1[i]).collect::<Vec<_>>(),
        d.iter().map(|&x| x as f32).collect::<Vec<_>>()
    );
    let other = clean.reset(&EpisodeKey::eval(9, 5));
    assert_ne!(obs(&noisy, &other)[..3], obs(&clean, &other)[..3]);
    // Over many episodes the noise has the stated σ.
    let mut sum2 = 0.0;
    for e in 0..400u64 {
        let s = clean.reset(&EpisodeKey::train(1, 0, e));
        let (a, b) = (obs(&clean, &s), obs(&noisy, &s));
        sum2 += (0..3).map(|i| ((b[i] - a[i]) as f64).powi(2)).sum::<f64>();
    }
    let sd = (sum2 / 1200.0).sqrt();
    assert!((sd - 0.1).abs() < 0.01, "σ {sd}");

    let late = env_with("[perturb]\naction_latency_steps = 1\n");
    let up = [0.5f32; 4];
    let (l1, i1) = late.step_info(&s, &up);
    let (h1, _) = clean.step_info(&s, &[0.0; 4]);
    assert_eq!(l1.dynamics, h1.dynamics, "first step: the rotors run zeros");
    assert_eq!(l1.prev_action, up, "the commanded action is remembered");
    let (_, ic) = clean.step_info(&s, &up);
    assert_eq!(
        i1.terms[5], ic.terms[5],
        "smoothness sees the commanded action"
    );
    let (l2, _) = late.step_info(&l1, &[0.0; 4]);
    let (c2, _) = clean.step_info(&h1, &up);
    assert_eq!(
        l2.dynamics, c2.dynamics,
        "second step: the first action acts"
    );
}
