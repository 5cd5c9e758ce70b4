//! `[randomize]` and `[curriculum]`: draws addressed by episode (the same in a batch, after a
//! checkpoint round trip and from the spec alone), starts perturbed within their ranges, the
//! curriculum's levels following training progress, evaluation always the full task, and bad
//! ranges refused with exit 2.

use ductbench::base::seed::{stream, Component};
use ductbench::env::batch::VecEnv;
use ductbench::env::{Env, EpisodeKey};
use ductbench::experiment::spec::Spec;
use ductbench::flight::{DuctFlight, FlightState};
use std::path::Path;
use std::process::Command;

const BIN: &str = env!("CARGO_BIN_EXE_ductbench");

fn ci_ppo() -> &'static Path {
    Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/bench-spec/ci-ppo.toml"
    ))
}

fn load(sets: &[&str]) -> Spec {
    let s: Vec<String> = sets.iter().map(|x| x.to_string()).collect();
    Spec::load_with(ci_ppo(), &s).unwrap()
}

fn dyn_bits(s: &FlightState) -> Vec<u64> {
    let d = &s.dynamics;
    let mut v: Vec<f64> = [d.p, d.v, d.w].iter().flat_map(|x| x.to_array()).collect();
    v.extend(d.q.to_array());
    v.extend(d.rpm);
    v.iter().map(|x| x.to_bits()).collect()
}

#[test]
fn draws_are_addressed_by_episode_in_a_batch_and_after_a_checkpoint_round_trip() {
    let spec = load(&["randomize.on=true"]);
    let r = &spec.randomize;
    let env = DuctFlight::new(&spec.flight());
    let nominal = DuctFlight::new(&load(&[]).flight());
    let n = 16;
    let mut venv = VecEnv::new(&env, n, 9, 2);
    let mut rng = stream(2, Component::Test, 0, 0);
    let mut seen = std::collections::BTreeSet::new();
    let mut resets = 0;
    for step in 0..400 {
        for (i, s) in venv.states().iter().enumerate() {
            let key = EpisodeKey::train(9, i as u32, venv.episodes()[i]);
            assert_eq!(s.key, key);
            let d = env.draw(s).expect("a training episode is randomised");
            let p = &r.params(&key).expect("a training key draws");
            let flight = spec.flight();
            assert_eq!(
                Some(d),
                r.draw(&key, &flight.vehicle, &flight.dynamics).as_ref(),
                "step {step} env {i}"
            );
            seen.insert(p.mass_scale.to_bits());
            for (x, [lo, hi]) in [
                (p.mass_scale, r.mass_scale),
                (p.inertia_scale, r.inertia_scale),
                (p.kf_scale, r.kf_scale),
                (p.km_scale, r.km_scale),
                (p.motor_time_constant_s, r.motor_time_constant_s),
            ] {
                assert!((lo..=hi).contains(&x), "{x} outside [{lo}, {hi}]");
            }
            assert!(p.action_latency_steps <= 1);
            assert!(p.start_tilt_rad <= r.start_tilt_deg.to_radians());
        }
        let a: Vec<f32> = (0..n * 4).map(|_| rng.range_f32(-0.3, 0.3)).collect();
        venv.step(&a);
        resets += venv
            .steps()
            .iter()
            .filter(|s| s.terminated || s.truncated)
            .count();
    }
    assert!(resets > 20, "the batch restarted episodes ({resets})");
    assert!(seen.len() > 30, "every episode draws its own values");
    // Evaluation episodes are never randomised, and a spec with the section off draws nothing.
    assert!(env.draw(&env.reset(&EpisodeKey::eval(9, 0))).is_none());
    assert!(r.params(&EpisodeKey::eval(9, 0)).is_none());
    assert!(load(&[])
        .randomize
        .params(&EpisodeKey::train(9, 0, 0))
        .is_none());

    // The start: moved across the duct, tilted and pushed, within the ranges.
    for i in 0..32u32 {
        let key = EpisodeKey::train(4, i, 7);
        let (s, s0) = (env.reset(&key), nominal.reset(&key));
        let p = r.params(&key).unwrap();
        let moved = s.dynamics.p - s0.dynamics.p;
        let limit = r.start_offset_m * 2f64.sqrt() + 1e-12;
        assert!(moved.norm() <= limit, "offset {}", moved.norm());
        let seg = env.duct(&s).segment(0);
        assert!(
            moved.dot(seg.dir).abs() < 1e-12,
            "the offset is across the duct"
        );
        let tilt = s.dynamics.q.body_z().z.clamp(-1.0, 1.0).acos();
        assert!((tilt - p.start_tilt_rad).abs() < 1e-9, "tilt {tilt}");
        let dv = s.dynamics.v - s0.dynamics.v;
        for (x, y) in dv.to_array().iter().zip(p.start_velocity_m_s) {
            assert!((x - y).abs() < 1e-12, "velocity {x} vs {y}");
        }
    }

    // A state through a checkpoint (serde, as the checkpoint codec: a value tree) makes the
    // same draw again and steps the same bits.
    let states = venv.states().to_vec();
    let tree = serde_json::to_value(&states).unwrap();
    let mut back: Vec<FlightState> = serde_json::from_value(tree).unwrap();
    let mut orig = states.clone();
    for k in 0..n {
        assert_eq!(env.draw(&back[k]).unwrap(), env.draw(&orig[k]).unwrap());
    }
    for _ in 0..50 {
        let a: Vec<f32> = (0..4).map(|_| rng.range_f32(-0.3, 0.3)).collect();
        for k in 0..n {
            if back[k].steps + 1 >= spec.env.episode_steps {
                continue;
            }
            let x = env.step_info_mut(&mut back[k], &a);
            let y = env.step_info_mut(&mut orig[k], &a);
            assert_eq!(x.step.reward.to_bits(), y.step.reward.to_bits());
            assert_eq!(dyn_bits(&back[k]), dyn_bits(&orig[k]));
        }
    }
    // Randomised flights differ from the nominal ones from the same start address.
    let key = EpisodeKey::train(9, 0, 0);
    let (mut a, mut b) = (env.reset(&key), nominal.reset(&key));
    for _ in 0..20 {
        env.step_info_mut(&mut a, &[0.1; 4]);
        nominal.step_info_mut(&mut b, &[0.1; 4]);
    }
    assert_ne!(dyn_bits(&a), dyn_bits(&b));
}

#[test]
fn curriculum_levels_follow_progress_and_evaluation_flies_the_full_task() {
    let spec = load(&[
        "curriculum.on=true",
        "curriculum.ramp=[0, 10]",
        "curriculum.levels=5",
        "curriculum.start_max_turn_deg=10.0",
        "curriculum.start_segment_length_m=[2.0, 2.5]",
    ]);
    let c = &spec.curriculum;
    assert_eq!(
        (0..=12).map(|p| c.level_at(p)).collect::<Vec<_>>(),
        [1, 1, 2, 2, 3, 3, 4, 4, 5, 5, 0, 0, 0]
    );
    let env = DuctFlight::new(&spec.flight());
    let max_turn = |s: &FlightState| {
        let d = env.duct(s);
        (0..d.num_segments())
            .map(|i| d.segment(i).turn_rad.abs())
            .fold(0.0, f64::max)
    };
    let min_len = |s: &FlightState| {
        let d = env.duct(s);
        (0..d.num_segments())
            .map(|i| d.segment(i).length_m)
            .fold(f64::INFINITY, f64::min)
    };
    let n = 32;
    let mut venv = VecEnv::new(&env, n, 3, 1);
    for s in venv.states() {
        assert_eq!(s.key.level, 1, "a batch starts at progress 0");
        assert!(max_turn(s) <= 10f64.to_radians() + 1e-12);
        assert!(min_len(s) >= 2.0 - 1e-12);
    }
    // From progress 10 on, new episodes fly the full task; running ones keep their level.
    venv.set_progress(10);
    let mut rng = stream(3, Component::Test, 0, 0);
    let mut full = 0;
    for _ in 0..300 {
        let a: Vec<f32> = (0..n * 4).map(|_| rng.range_f32(-1.0, 1.0)).collect();
        venv.step(&a);
        for (i, s) in venv.states().iter().enumerate() {
            let expect = if venv.episodes()[i] == 0 { 1 } else { 0 };
            assert_eq!(s.key.level, expect);
            full += (s.key.level == 0) as usize;
        }
    }
    assert!(full > 0);
    let widest = venv
        .states()
        .iter()
        .filter(|s| s.key.level == 0)
        .map(max_turn)
        .fold(0.0, f64::max);
    assert!(widest > 10f64.to_radians(), "full-task ducts turn further");
    // The duct of a level-k key is the generator's duct of that level's spec.
    let key = EpisodeKey::train(3, 5, 2).at_level(3);
    let d = env.duct_for(&key);
    let want = ductbench::sim::duct::Duct::generate(
        &c.duct_at(3, &spec.duct),
        &mut key.stream(Component::DuctGen, Component::EvalDuct),
    )
    .unwrap();
    assert_eq!(format!("{d:?}"), format!("{want:?}"));
    // Evaluation keys are always the full task, and a level-k evaluation state is refused.
    let e = env.reset(&EpisodeKey::eval(3, 1));
    assert_eq!(e.key.level, 0);
    let mut bad = e.clone();
    bad.key.level = 2;
    assert!(env.check_state(&bad).is_err());
    let mut beyond = env.reset(&EpisodeKey::train(3, 0, 0));
    beyond.key.level = 6;
    assert!(env
        .check_state(&beyond)
        .unwrap_err()
        .contains("curriculum level 6"));
    // A level-0 key serialises as before the curriculum existed (no `level` field).
    let json = serde_json::to_string(&EpisodeKey::train(3, 0, 0)).unwrap();
    assert!(!json.contains("level"), "{json}");
}

#[test]
fn sections_are_hashed_only_when_on_and_bad_ranges_exit_2_writing_nothing() {
    let plain = load(&[]).hash();
    assert_eq!(load(&["randomize.mass_scale=[0.5, 2.0]"]).hash(), plain);
    assert_eq!(load(&["curriculum.levels=3"]).hash(), plain);
    let on = load(&["randomize.on=true"]).hash();
    assert_ne!(on, plain);
    assert_ne!(
        load(&["randomize.on=true", "randomize.mass_scale=[1.0, 1.0]"]).hash(),
        on
    );
    assert_ne!(load(&["curriculum.on=true"]).hash(), plain);

    let d = tempfile::tempdir().unwrap();
    for (set, field, says) in [
        (
            "randomize.mass_scale=[1.2, 0.9]",
            "randomize.mass_scale",
            "lo <= hi",
        ),
        (
            "randomize.mass_scale=[0.1, 1.0]",
            "randomize.mass_scale[0]",
            "allowed [0.5, 2]",
        ),
        (
            "randomize.action_latency_steps=[0, 2]",
            "randomize.action_latency_steps[1]",
            "allowed",
        ),
        (
            "randomize.motor_time_constant_s=[-0.01, 0.05]",
            "randomize.motor_time_constant_s[0]",
            "allowed",
        ),
        (
            "randomize.start_tilt_deg=90",
            "randomize.start_tilt_deg",
            "allowed",
        ),
        ("curriculum.unit=timestep", "curriculum.unit", "update"),
        ("curriculum.ramp=[5, 5]", "curriculum.ramp", "start < end"),
        ("curriculum.levels=0", "curriculum.levels", "allowed"),
        (
            "curriculum.start_max_turn_deg=120",
            "curriculum.start_max_turn_deg",
            "allowed",
        ),
    ] {
        let target = d.path().join("run");
        let o = Command::new(BIN)
            .args(["train", "--quiet", "--seed", "1", "--spec"])
            .arg(ci_ppo())
            .args(["--set", "curriculum.on=true", "--set", "randomize.on=true"])
            .args(["--set", set, "--out"])
            .arg(&target)
            .output()
            .unwrap();
        assert_eq!(o.status.code(), Some(2), "--set {set}");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(
            err.contains(field) && err.contains(says),
            "--set {set}: {err}"
        );
        assert!(!target.exists(), "--set {set} wrote the run folder");
    }
}

#[test]
fn fly_training_env_records_each_draw_and_flies_the_training_duct() {
    let d = tempfile::tempdir().unwrap();
    let out = d.path().join("fly");
    let o = Command::new(BIN)
        .args([
            "fly",
            "--seed",
            "5",
            "--training-env",
            "2",
            "--episodes",
            "3",
        ])
        .args(["--spec"])
        .arg(Path::new(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/bench-spec/ci-scripted.toml"
        )))
        .args(["--set", "randomize.on=true", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let spec = Spec::load_with(
        Path::new(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/bench-spec/ci-scripted.toml"
        )),
        &["randomize.on=true".to_string()],
    )
    .unwrap();
    let csv = std::fs::read_to_string(out.join("randomization.csv")).unwrap();
    let want = ductbench::experiment::fly::randomization_csv(
        &spec.randomize,
        &(0..3)
            .map(|e| EpisodeKey::train(5, 2, e))
            .collect::<Vec<_>>(),
        &spec.hash(),
    );
    assert_eq!(csv, want);
    let rows: Vec<&str> = csv.lines().collect();
    assert_eq!(rows.len(), 4);
    assert!(rows[1].starts_with("2,0,train,true,"), "{}", rows[1]);
    // Its ducts are the training ducts of slot 2.
    let env = DuctFlight::new(&spec.flight());
    let recs: Vec<_> = (0..3)
        .map(|e| {
            let duct = env.duct_for(&EpisodeKey::train(5, 2, e));
            ductbench::sim::duct::DuctRecord::new(&duct, &spec.hash(), 5, e as u32)
        })
        .collect();
    let mut want = serde_json::to_string_pretty(&recs).unwrap();
    want.push('\n');
    assert_eq!(
        std::fs::read_to_string(out.join("ducts.json")).unwrap(),
        want
    );
}
