//! `ductbench bench env`: the JSON report's shape and sanity (never its speed), bad input.

use std::process::Command;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_ductbench"))
}

/// The JSON object `ductbench <args>` prints (it must succeed).
fn json(args: &[&str]) -> serde_json::Value {
    let out = bin().args(args).output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

#[test]
fn bench_env_json_reports_both_thread_counts_episode_length_and_reset_cost() {
    let out = bin()
        .args([
            "bench", "env", "--envs", "64", "--steps", "40", "--repeat", "3", "--format", "json",
        ])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["envs"], 64);
    assert_eq!(v["steps"], 40);
    assert_eq!(v["repeat"], 3);
    // 64 envs ask for no huge pages.
    assert_eq!(v["huge_page_regions"], serde_json::json!([0, 0]));
    let cases = v["cases"].as_array().unwrap();
    let threads: Vec<u64> = cases
        .iter()
        .map(|c| c["threads"].as_u64().unwrap())
        .collect();
    assert_eq!(threads, [1, 2]);
    for c in cases {
        let f = |k: &str| c[k].as_f64().unwrap();
        let trials: Vec<f64> = c["trials"]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap())
            .collect();
        assert_eq!(trials.len(), 3);
        let mut sorted = trials.clone();
        sorted.sort_by(f64::total_cmp);
        // The figures are the trials' median, best and worst (JSON rounds to whole steps/s).
        assert_eq!(f("env_steps_per_s"), sorted[1].round());
        assert_eq!(f("best_env_steps_per_s"), sorted[2].round());
        assert_eq!(f("worst_env_steps_per_s"), sorted[0].round());
        assert!(sorted[0] > 0.0);
        let ns = f("ns_per_env_step_per_thread");
        let expect = 1e9 / sorted[1] * f("threads");
        assert!(
            (ns - expect).abs() <= 0.051 + 1e-9 * expect,
            "{ns} vs {expect}"
        );
    }
    // Random actions crash a drone within a few dozen steps (the time limit is 2000).
    let len = v["mean_episode_steps"].as_f64().unwrap();
    assert!((2.0..200.0).contains(&len), "mean episode length {len}");
    assert!(v["reset_ns"].as_f64().unwrap() > 0.0);
}

#[test]
fn bench_env_refuses_zero_steps_envs_and_repeats() {
    for args in [
        ["--steps", "0"],
        ["--envs", "0"],
        ["--repeat", "0"],
        ["--repeat", "101"],
    ] {
        let out = bin().args(["bench", "env"]).args(args).output().unwrap();
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(args[0]), "{args:?}: {err}");
    }
}

/// `bench ppo|sac --format json`: the machine, the peaks, each figure beside its floor, and
/// the ratios consistent with the figures they are made of (never the speed itself).
#[test]
fn bench_ppo_and_sac_json_report_the_machine_peaks_and_floors() {
    let close = |a: f64, b: f64| (a - b).abs() <= 1e-9 * b.abs().max(1.0);
    let machine = |v: &serde_json::Value| {
        let m = &v["machine"];
        assert!(!m["cpu_model"].as_str().unwrap().is_empty());
        assert!(m["logical_cpus"].as_u64().unwrap() >= 1);
        let isa = m["isa_path"].as_str().unwrap();
        assert!(["avx512f", "avx2+fma", "portable"].contains(&isa), "{isa}");
    };
    let v = json(&[
        "bench",
        "ppo",
        "--envs",
        "64",
        "--rollout",
        "16",
        "--updates",
        "2",
        "--format",
        "json",
    ]);
    machine(&v);
    let f = |k: &str| v[k].as_f64().unwrap();
    assert_eq!(v["sizes"], serde_json::json!([64, 16, 8, 2]));
    assert_eq!(v["updates"].as_array().unwrap().len(), 2);
    assert!(close(
        f("floor_s"),
        f("gflop_per_update") / f("peak_gflops")
    ));
    assert!(close(
        f("floor1_s"),
        f("gflop_per_update") / f("peak1_gflops")
    ));
    assert!(close(f("best_over_floor"), f("best_s") / f("floor_s")));
    assert!(close(f("fraction_of_peak"), f("floor_s") / f("best_s")));
    let best = v["updates"]
        .as_array()
        .unwrap()
        .iter()
        .map(|u| u["total_s"].as_f64().unwrap())
        .fold(f64::INFINITY, f64::min);
    assert!(close(best, f("best_s")));
    // Of two updates the median is the upper (slower) one.
    let worst = v["updates"]
        .as_array()
        .unwrap()
        .iter()
        .map(|u| u["total_s"].as_f64().unwrap())
        .fold(0.0, f64::max);
    assert!(close(worst, f("median_s")));
    assert!(close(f("median_over_floor"), f("median_s") / f("floor_s")));

    let v = json(&["bench", "sac", "--quick", "--format", "json"]);
    machine(&v);
    for (key, cols) in [("gradient_steps", "ratio"), ("timesteps", "over_floor")] {
        let cases = v[key].as_array().unwrap();
        let threads: Vec<u64> = cases
            .iter()
            .map(|c| c["threads"].as_u64().unwrap())
            .collect();
        assert_eq!(threads, [1, 2], "{key}");
        for c in cases {
            let g = |k: &str| c[k].as_f64().unwrap();
            if key == "timesteps" {
                assert_eq!(c["envs"], 4096);
                assert!(g("best_ms") <= g("ms"));
                assert!(close(g(cols), g("ms") / g("floor_ms")));
                // The parts are timed inside the timestep, the whole around the loop.
                let parts = g("acting_ms") + g("env_ms") + g("learning_ms");
                assert!(
                    ["acting_ms", "env_ms", "learning_ms"]
                        .iter()
                        .all(|k| g(k) > 0.0),
                    "{c}"
                );
                assert!(parts <= g("ms") && parts >= 0.9 * g("ms"), "{c}");
            } else {
                assert!(close(
                    g(cols),
                    g("grad_steps_per_s") / g("skrl_grad_steps_per_s")
                ));
            }
        }
    }
}

/// `bench nn --quick --format json`: each case's fractions against its own peak and
/// reference, and the product-by-product profile (every product of both networks once, its
/// FLOP and time shares summing to 1).
#[test]
fn bench_nn_json_reports_fractions_and_the_products_one_by_one() {
    let v = json(&["bench", "nn", "--quick", "--format", "json"]);
    let close = |a: f64, b: f64| (a - b).abs() <= 1e-9 * b.abs().max(1.0);
    let peak = |t: u64| {
        v[if t == 1 {
            "build_peak_gflops"
        } else {
            "build_peak2_gflops"
        }]
        .as_f64()
        .unwrap()
    };
    for c in v["cases"].as_array().unwrap() {
        let g = |k: &str| c[k].as_f64().unwrap();
        assert!(close(
            g("fraction_of_peak"),
            g("gflops") / peak(c["threads"].as_u64().unwrap())
        ));
        assert!(close(
            g("ratio_to_reference"),
            g("gflops") / g("reference_gflops")
        ));
    }
    let shapes = v["shapes"].as_array().unwrap();
    // Three layers per net: forward and weight gradient each, input gradient past the first.
    assert_eq!(shapes.len(), 2 * (3 + 3 + 2));
    let sum = |k: &str| shapes.iter().map(|c| c[k].as_f64().unwrap()).sum::<f64>();
    assert!(close(sum("share_of_flops"), 1.0) && close(sum("share_of_time"), 1.0));
    for c in shapes {
        let mnk: Vec<u64> = c["mnk"]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_u64().unwrap())
            .collect();
        assert!(mnk.contains(&4096), "{mnk:?}");
        assert!(close(
            c["fraction_of_peak"].as_f64().unwrap(),
            c["gflops"].as_f64().unwrap() / peak(1)
        ));
        // The ELU's share: exactly the hidden layers' forwards, a fraction of their time.
        let hidden_forward = c["phase"] == "forward" && c["layer"].as_u64().unwrap() < 2;
        match c["elu_share"].as_f64() {
            Some(e) => assert!(hidden_forward && e < 1.0, "{c}"),
            None => assert!(!hidden_forward && c["elu_share"].is_null(), "{c}"),
        }
    }
}
