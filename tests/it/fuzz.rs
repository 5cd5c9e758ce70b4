//! Robustness fuzzing (proptest, a fixed seed and a bounded number of cases, so CI runs the same
//! inputs every time): every input reader answers arbitrary and mutated input with an error
//! value (exit 2 from the CLI), never a panic or an abort. Covered: the spec loader, the seeds
//! file, the policy decoder (mutations of a valid file with its checksum recomputed, so the
//! decoder itself is reached), and the `dynamics` command's action and init CSVs.

#[allow(dead_code)] // fuzz uses only the toy tasks
use crate::common;

use ductbench::base::seed::{stream, Component};
use ductbench::experiment::spec::Spec;
use ductbench::learn::policy::MeanPolicy;
use ductbench::nn::shape::MlpShape;
use proptest::prelude::*;
use std::path::Path;

fn config(cases: u32, seed: u64) -> ProptestConfig {
    ProptestConfig {
        cases,
        rng_seed: proptest::test_runner::RngSeed::Fixed(seed),
        failure_persistence: None,
        ..ProptestConfig::default()
    }
}

/// Text pieces a spec is made of, so the fuzzer reaches the validation and not only the TOML
/// parser.
fn spec_text() -> impl Strategy<Value = String> {
    let keys = prop::sample::select(vec![
        "name = \"a\"",
        "algo = \"ppo\"",
        "algo = \"sac\"",
        "[duct]",
        "[ppo]",
        "[sac]",
        "[env]",
        "[dynamics]",
        "[vehicle]",
        "segments = ",
        "side_m = ",
        "plane_normal = ",
        "num_envs = ",
        "rollout_steps = ",
        "mini_batches = ",
        "checkpoints = ",
        "buffer_size = ",
        "log_std_bounds = ",
        "integrator = ",
        "mass_kg = ",
        "episode_steps = ",
    ]);
    let values = prop::sample::select(vec![
        "0",
        "1",
        "-1",
        "7",
        "1e308",
        "-1e308",
        "nan",
        "inf",
        "-inf",
        "[0, 0, 0]",
        "[1, 2]",
        "[-inf, inf]",
        "\"genesis\"",
        "\"x\"",
        "65535",
        "100000",
        "[]",
        "true",
    ]);
    prop::collection::vec((keys, values, any::<bool>()), 0..12).prop_map(|parts| {
        parts
            .into_iter()
            .map(|(k, v, with)| {
                if k.ends_with("= ") && with {
                    format!("{k}{v}\n")
                } else {
                    format!("{k}\n")
                }
            })
            .collect()
    })
}

fn tiny_policy() -> Vec<u8> {
    let actor = MlpShape::new(&[3, 4, 2]);
    let mut s = stream(1, Component::Test, 0, 0);
    MeanPolicy {
        params: actor.init(&mut s),
        actor,
        scaler: Some(ductbench::learn::scaler::RunningStandardScaler::new(3)),
        log_std: vec![0.0; 2],
        tanh: false,
    }
    .to_bytes()
}

/// `bytes` with the FNV-1a 64 trailer recomputed (the decoder then sees the mutation).
fn reseal(mut bytes: Vec<u8>) -> Vec<u8> {
    if bytes.len() >= 16 {
        let body = bytes.len() - 8;
        let h = ductbench::base::hash::fnv1a64(&bytes[..body]);
        bytes[body..].copy_from_slice(&h.to_le_bytes());
    }
    bytes
}

fn dynamics(dir: &Path, actions: &str, init: Option<&str>) -> ductbench::base::error::Result<()> {
    let a = dir.join("a.csv");
    std::fs::write(&a, actions).unwrap();
    let init = init.map(|t| {
        let p = dir.join("init.csv");
        std::fs::write(&p, t).unwrap();
        p
    });
    ductbench::cli::dynamics::run(ductbench::cli::dynamics::DynamicsArgs {
        spec: Path::new(env!("CARGO_MANIFEST_DIR")).join("bench-spec/ci-ppo.toml"),
        actions: a,
        init,
        walls: None,
        out: dir.join("out.csv"),
    })
}

proptest! {
    #![proptest_config(config(400, 0x6675_7a7a))]

    #[test]
    fn spec_loader_never_panics(text in spec_text(), junk in ".{0,40}") {
        for t in [text.clone(), format!("{text}{junk}")] {
            if let Err(e) = Spec::from_toml(&t, Path::new("f.toml")) {
                prop_assert_eq!(e.exit_code(), 2);
            }
        }
    }

    #[test]
    fn seeds_reader_never_panics(text in "[0-9# \\-a-z\\n]{0,60}") {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("s.txt");
        std::fs::write(&p, &text).unwrap();
        if let Err(e) = ductbench::experiment::profile::read_seeds(&p) {
            prop_assert_eq!(e.exit_code(), 2);
        }
    }
}

proptest! {
    #![proptest_config(config(300, 0x706f_6c79))]

    #[test]
    fn policy_decoder_never_panics(
        edits in prop::collection::vec((any::<prop::sample::Index>(), any::<u8>()), 1..6),
        cut in any::<prop::sample::Index>(),
        truncate in any::<bool>(),
    ) {
        let mut b = tiny_policy();
        for (i, v) in &edits {
            let at = 8 + i.index(b.len() - 16); // past the magic, before the checksum
            b[at] = *v;
        }
        if truncate {
            let n = 16 + cut.index(b.len() - 16);
            b.truncate(n);
        }
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("ckpt-1.policy");
        std::fs::write(&p, reseal(b)).unwrap();
        if let Err(e) = MeanPolicy::load(&p) {
            prop_assert_eq!(e.exit_code(), 2);
        }
    }
}

proptest! {
    #![proptest_config(config(150, 0x6479_6e63))]

    #[test]
    fn dynamics_csv_readers_never_panic(
        rows in prop::collection::vec("[-0-9.eEnaif, ]{0,30}", 0..6),
        header in prop::sample::select(vec!["a0,a1,a2,a3", "a0,a1,a2", "x", ""]),
        init in prop::option::of("[-0-9.e, ]{0,60}"),
    ) {
        let d = tempfile::tempdir().unwrap();
        let actions = format!("{header}\n{}\n", rows.join("\n"));
        let init = init.map(|r| format!("x,y,z,qw,qx,qy,qz,vx,vy,vz,wx,wy,wz\n{r}\n"));
        if let Err(e) = dynamics(d.path(), &actions, init.as_deref()) {
            prop_assert_eq!(e.exit_code(), 2);
            prop_assert!(!d.path().join("out.csv").exists(), "partial output");
        }
    }
}

/// A tiny PPO run on the point-mass task stopped after update 3, its checkpoint-2 state as
/// bytes, and the config.
fn tiny_ppo_state(dir: &Path) -> (Vec<u8>, ductbench::learn::ppo::PpoConfig) {
    let cfg = ductbench::learn::ppo::PpoConfig {
        num_envs: 4,
        rollout_steps: 8,
        updates: 4,
        checkpoints: vec![2, 4],
        hidden: vec![4],
        learning_epochs: 1,
        mini_batches: 2,
        ..ductbench::learn::ppo::PpoConfig::default()
    };
    let env = common::toy::PointMass::default();
    let opts = ductbench::learn::runfolder::TrainOptions {
        stop_after_update: Some(3),
        ..ductbench::learn::runfolder::TrainOptions::new(dir)
    };
    ductbench::learn::ppo::train::train_ppo(&env, &cfg, 1, &opts, &mut |_: &MeanPolicy, _| vec![])
        .unwrap();
    let st = ductbench::learn::runfolder::checkpoint_path(dir, 2, "state");
    (std::fs::read(st).unwrap(), cfg)
}

proptest! {
    #![proptest_config(config(120, 0x7374_6174))]

    /// A mutated PPO checkpoint state (checksum recomputed) resumes or is refused with an error;
    /// it never panics or aborts (counts and sizes are checked before anything is allocated).
    #[test]
    fn ppo_state_decoder_never_panics(
        edits in prop::collection::vec((any::<prop::sample::Index>(), any::<u8>()), 1..4),
    ) {
        let d = tempfile::tempdir().unwrap();
        let (mut b, cfg) = tiny_ppo_state(d.path());
        for (i, v) in &edits {
            let at = 8 + i.index(b.len() - 16);
            b[at] = *v;
        }
        let st = ductbench::learn::runfolder::checkpoint_path(d.path(), 2, "state");
        std::fs::write(&st, reseal(b)).unwrap();
        let env = common::toy::PointMass::default();
        let opts = ductbench::learn::runfolder::TrainOptions {
            resume: true,
            ..ductbench::learn::runfolder::TrainOptions::new(d.path())
        };
        let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            ductbench::learn::ppo::train::train_ppo(&env, &cfg, 1, &opts, &mut |_: &MeanPolicy, _| vec![])
        }));
        match r {
            Ok(Ok(_)) => {}
            // Refused as bad input (2), or as a failed check (1: a stored CSV whose columns
            // no longer match); an error value either way.
            Ok(Err(e)) => prop_assert!(matches!(e.exit_code(), 1 | 2), "{}", e),
            Err(_) => prop_assert!(false, "resume panicked"),
        }
    }
}
