//! `ductbench fly`: outputs, single-episode replay, bad input.

use std::path::Path;
use std::process::Command;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_ductbench"))
}

fn spec(dir: &Path, extra: &str) -> std::path::PathBuf {
    let p = dir.join(format!(
        "s{:016x}.toml",
        ductbench::base::hash::fnv1a64(extra.as_bytes())
    ));
    std::fs::write(&p, format!("name = \"s\"\n[eval]\nepisodes = 4\n{extra}")).unwrap();
    p
}

#[test]
fn fly_writes_four_files_and_a_single_episode_replays_byte_identically() {
    let d = tempfile::tempdir().unwrap();
    let s = spec(d.path(), "");
    let full = d.path().join("full");
    let st = bin()
        .args(["fly", "--spec"])
        .arg(&s)
        .args(["--seed", "5", "--out"])
        .arg(&full)
        .status()
        .unwrap();
    assert!(st.success());
    for f in [
        "eval.csv",
        "ducts.json",
        "trajectories.csv",
        "trajectory.svg",
    ] {
        assert!(full.join(f).exists(), "{f}");
    }
    let eval = std::fs::read_to_string(full.join("eval.csv")).unwrap();
    let lines: Vec<&str> = eval.lines().collect();
    assert_eq!(lines.len(), 2);
    assert!(lines[0].starts_with(
        "policy,episodes,avg_reward,avg_waypoints_passed,waypoints_total,avg_collisions"
    ));
    assert!(lines[1].starts_with("scripted,4,"));
    let ducts: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(full.join("ducts.json")).unwrap()).unwrap();
    assert_eq!(ducts.as_array().unwrap().len(), 4);
    assert_eq!(ducts[2]["index"], 2);
    let svg = std::fs::read_to_string(full.join("trajectory.svg")).unwrap();
    assert!(svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"));

    let one = d.path().join("one");
    let st = bin()
        .args(["fly", "--spec"])
        .arg(&s)
        .args(["--seed", "5", "--episode", "2", "--out"])
        .arg(&one)
        .status()
        .unwrap();
    assert!(st.success());
    let all = std::fs::read_to_string(full.join("trajectories.csv")).unwrap();
    let ep2: String = all
        .lines()
        .filter(|l| l.starts_with("2,"))
        .map(|l| format!("{l}\n"))
        .collect();
    let single = std::fs::read_to_string(one.join("trajectories.csv")).unwrap();
    let body: String = single.lines().skip(1).map(|l| format!("{l}\n")).collect();
    assert!(!ep2.is_empty());
    assert_eq!(body, ep2);
    // Same run twice: same bytes.
    let again = d.path().join("again");
    bin()
        .args(["fly", "--spec"])
        .arg(&s)
        .args(["--seed", "5", "--out"])
        .arg(&again)
        .status()
        .unwrap();
    for f in [
        "eval.csv",
        "ducts.json",
        "trajectories.csv",
        "trajectory.svg",
    ] {
        assert_eq!(
            std::fs::read(full.join(f)).unwrap(),
            std::fs::read(again.join(f)).unwrap(),
            "{f}"
        );
    }
}

#[test]
fn bad_input_exits_2_with_a_message_and_writes_nothing() {
    let d = tempfile::tempdir().unwrap();
    let out = d.path().join("out");
    let cases: Vec<(Vec<String>, &str)> = vec![
        (vec!["--spec".into(), "nope.toml".into()], "nope.toml"),
        (
            vec![
                "--spec".into(),
                spec(d.path(), "[env]\nepisode_steps = 0\n")
                    .display()
                    .to_string(),
            ],
            "env.episode_steps",
        ),
        (
            vec![
                "--spec".into(),
                spec(d.path(), "").display().to_string(),
                "--episodes".into(),
                "0".into(),
            ],
            "--episodes",
        ),
        (
            vec![
                "--spec".into(),
                spec(d.path(), "").display().to_string(),
                "--policy".into(),
                "nope.policy".into(),
            ],
            "nope.policy",
        ),
        // Past the seed streams' episode address (it used to panic in seed.rs), and a count
        // whose buffers could not be allocated (it used to abort).
        (
            vec![
                "--spec".into(),
                spec(d.path(), "").display().to_string(),
                "--episode".into(),
                "1099511627776".into(),
            ],
            "--episode",
        ),
        (
            vec![
                "--spec".into(),
                spec(d.path(), "").display().to_string(),
                "--episodes".into(),
                "4000000000".into(),
            ],
            "--episodes",
        ),
    ];
    for (args, needle) in cases {
        let o = bin()
            .arg("fly")
            .args(&args)
            .args(["--seed", "1", "--out"])
            .arg(&out)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(needle), "{args:?}: {err}");
        assert!(!out.exists(), "{args:?} wrote output");
    }
}

#[test]
fn a_saved_checkpoint_policy_flies_and_matches_its_checkpoint_row() {
    let d = tempfile::tempdir().unwrap();
    let spec = Path::new(env!("CARGO_MANIFEST_DIR")).join("bench-spec/ci-ppo.toml");
    let run = d.path().join("run");
    let st = bin()
        .args([
            "train",
            "--quiet",
            "--threads",
            "1",
            "--seed",
            "3",
            "--spec",
        ])
        .arg(&spec)
        .arg("--out")
        .arg(&run)
        .status()
        .unwrap();
    assert!(st.success());
    let out = d.path().join("fly");
    let st = bin()
        .args(["fly", "--seed", "3", "--spec"])
        .arg(&spec)
        .arg("--policy")
        .arg(run.join("ckpt-2.policy"))
        .arg("--out")
        .arg(&out)
        .status()
        .unwrap();
    assert!(st.success());
    // The evaluation of checkpoint 2 during training and the replay of its saved policy agree.
    let ck = std::fs::read_to_string(run.join("checkpoints.csv")).unwrap();
    let row2: Vec<&str> = ck.lines().nth(2).unwrap().split(',').collect();
    let ev = std::fs::read_to_string(out.join("eval.csv")).unwrap();
    let ev: Vec<&str> = ev.lines().nth(1).unwrap().split(',').collect();
    assert_eq!(row2[0], "2");
    assert_eq!(
        &row2[2..],
        &ev[2..],
        "checkpoint row vs fly of the saved policy"
    );
}

#[test]
fn fly_refuses_more_trajectory_rows_than_memory_holds_before_writing() {
    if ductbench::base::io::mem_available_bytes().is_none() {
        eprintln!("skipped: /proc/meminfo is not readable here, so no memory check runs");
        return;
    }
    let d = tempfile::tempdir().unwrap();
    let s = spec(d.path(), "");
    let out = d.path().join("big");
    // 100,000 episodes of up to 10^7 steps: ≈465 TiB of rows.
    let o = bin()
        .args(["fly", "--spec"])
        .arg(&s)
        .args([
            "--seed",
            "5",
            "--episodes",
            "100000",
            "--set",
            "env.episode_steps=10000000",
            "--out",
        ])
        .arg(&out)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("--episodes") && err.contains("GiB"), "{err}");
    assert!(!out.exists());
}

// ---- `ductbench evaluate` and `ductbench robustness` on a ci run ----

/// A trained `ci-ppo` run folder (8 updates, a policy at every checkpoint), made once.
fn ci_run() -> &'static Path {
    static RUN: std::sync::OnceLock<tempfile::TempDir> = std::sync::OnceLock::new();
    RUN.get_or_init(|| {
        let d = tempfile::tempdir().unwrap();
        let root = Path::new(env!("CARGO_MANIFEST_DIR"));
        let st = bin()
            .arg("train")
            .arg("--spec")
            .arg(root.join("bench-spec/ci-ppo.toml"))
            .args(["--seed", "20250822", "--threads", "1", "--out"])
            .arg(d.path())
            .output()
            .unwrap();
        assert!(
            st.status.success(),
            "{}",
            String::from_utf8_lossy(&st.stderr)
        );
        d
    })
    .path()
}

fn run_cmd(args: &[&str], paths: &[(&str, &Path)]) -> std::process::Output {
    let mut c = bin();
    c.args(args);
    for (flag, p) in paths {
        c.arg(flag).arg(p);
    }
    c.output().unwrap()
}

#[test]
fn evaluate_reproduces_checkpoints_csv_and_is_the_same_on_any_thread_count() {
    let run = ci_run();
    let d = tempfile::tempdir().unwrap();
    // With the run's own spec and episode count, every row is the run's checkpoint row.
    let (o1, o2) = (d.path().join("t1"), d.path().join("t2"));
    for (o, t) in [(&o1, "1"), (&o2, "2")] {
        let out = run_cmd(
            &["evaluate", "--threads", t],
            &[("--run", run), ("--out", o)],
        );
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
    let e1 = std::fs::read_to_string(o1.join("eval.csv")).unwrap();
    assert_eq!(e1, std::fs::read_to_string(o2.join("eval.csv")).unwrap());
    let ckpt = std::fs::read_to_string(run.join("checkpoints.csv")).unwrap();
    assert_eq!(
        e1, ckpt,
        "evaluate with the run's spec re-derives checkpoints.csv"
    );
    assert_eq!(e1.lines().count(), 9, "header + 8 checkpoints");
    // More episodes: other numbers, the interval columns narrower, the hash of the new spec.
    let o3 = d.path().join("more");
    let out = run_cmd(
        &["evaluate", "--episodes", "6", "--threads", "2"],
        &[("--run", run), ("--out", &o3)],
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let e3 = std::fs::read_to_string(o3.join("eval.csv")).unwrap();
    let header: Vec<&str> = e3.lines().next().unwrap().split(',').collect();
    let col = |name: &str| header.iter().position(|c| *c == name).unwrap();
    let row: Vec<&str> = e3.lines().nth(8).unwrap().split(',').collect();
    assert_eq!(row[col("eval_episodes")], "6");
    assert_eq!(row[col("checkpoint")], "8");
    let mut spec = ductbench::experiment::spec::Spec::load(&run.join("spec.toml")).unwrap();
    assert_ne!(row[col("spec_hash")], spec.hash());
    spec.eval.episodes = 6;
    assert_eq!(row[col("spec_hash")], spec.hash());
    let (lo, hi): (f64, f64) = (
        row[col("finish_rate_lo")].parse().unwrap(),
        row[col("finish_rate_hi")].parse().unwrap(),
    );
    let rate: f64 = row[col("finish_rate")].parse().unwrap();
    assert!(
        lo <= rate && rate <= hi && hi - lo > 0.2,
        "{lo} {rate} {hi}"
    );
}

#[test]
fn evaluate_refuses_bad_input_with_exit_2_and_writes_nothing() {
    let run = ci_run();
    let d = tempfile::tempdir().unwrap();
    let check = |dir: &Path, extra: &[&str], want: &str| {
        let out_dir = d.path().join("out");
        let mut args = vec!["evaluate"];
        args.extend_from_slice(extra);
        let o = run_cmd(&args, &[("--run", dir), ("--out", &out_dir)]);
        let err = String::from_utf8_lossy(&o.stderr).to_string();
        assert_eq!(o.status.code(), Some(2), "{want}: {err}");
        assert!(err.contains(want), "want {want:?} in {err}");
        assert!(!out_dir.exists(), "{want}: no output");
    };
    // Not a run folder.
    check(d.path(), &[], "run.id");
    // A run folder without policies.
    let bare = d.path().join("bare");
    std::fs::create_dir(&bare).unwrap();
    for f in ["run.id", "spec.toml", "checkpoints.csv"] {
        std::fs::copy(run.join(f), bare.join(f)).unwrap();
    }
    check(&bare, &[], "ckpt-<k>.policy");
    // Policies of another spec: spec.toml no longer hashes to run.id's.
    let other = d.path().join("other");
    std::fs::create_dir(&other).unwrap();
    for e in std::fs::read_dir(run).unwrap().flatten() {
        if e.path().is_file() {
            std::fs::copy(e.path(), other.join(e.file_name())).unwrap();
        }
    }
    let s = std::fs::read_to_string(other.join("spec.toml")).unwrap();
    std::fs::write(
        other.join("spec.toml"),
        s.replacen("episode_steps = 1500", "episode_steps = 1400", 1),
    )
    .unwrap();
    check(&other, &[], "another spec");
    // An unknown override.
    check(run, &["--set", "env.no_such_field=1"], "unknown key");
}

#[test]
fn robustness_flies_the_suite_deterministically_and_refuses_bad_input() {
    let run = ci_run();
    let d = tempfile::tempdir().unwrap();
    let policy = run.join("ckpt-8.policy");
    let (o1, o2) = (d.path().join("r1"), d.path().join("r2"));
    for (o, t) in [(&o1, "1"), (&o2, "2")] {
        let out = run_cmd(
            &["robustness", "--episodes", "3", "--threads", t],
            &[("--policy", &policy), ("--out", o)],
        );
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
    let r1 = std::fs::read_to_string(o1.join("robustness.csv")).unwrap();
    assert_eq!(
        r1,
        std::fs::read_to_string(o2.join("robustness.csv")).unwrap()
    );
    let names: Vec<&str> = r1
        .lines()
        .skip(1)
        .map(|l| l.split(',').nth(1).unwrap())
        .collect();
    assert_eq!(
        names,
        [
            "nominal",
            "mass+10%",
            "mass-10%",
            "kf+10%",
            "kf-10%",
            "motor-lag-20ms",
            "motor-lag-50ms",
            "drag",
            "wall-effect",
            "obs-noise",
            "latency-1",
            "duct-3d"
        ]
    );
    assert!(r1.lines().skip(1).all(|l| l.starts_with("robustness-v1,")));
    // The nominal row is the evaluation of the same policy with the same episodes.
    let ev = d.path().join("ev");
    let out = run_cmd(
        &["evaluate", "--episodes", "3"],
        &[("--run", run), ("--out", &ev)],
    );
    assert!(out.status.success());
    let e = std::fs::read_to_string(ev.join("eval.csv")).unwrap();
    let tail = |l: &str, skip: usize| l.split(',').skip(skip).collect::<Vec<_>>().join(",");
    assert_eq!(
        tail(r1.lines().nth(1).unwrap(), 2),
        tail(e.lines().nth(8).unwrap(), 2)
    );
    // Every perturbation is another spec, and most of them change the flight.
    let hashes: std::collections::BTreeSet<String> = r1
        .lines()
        .skip(1)
        .map(|l| l.split(',').rev().nth(1).unwrap().to_string())
        .collect();
    assert_eq!(hashes.len(), 12);
    let metrics: std::collections::BTreeSet<String> = r1
        .lines()
        .skip(1)
        .map(|l| {
            let c: Vec<&str> = l.split(',').collect();
            c[2..c.len() - 2].join(",")
        })
        .collect();
    assert!(metrics.len() >= 10, "{metrics:?}");
    // Bad input: a policy file that does not exist; no run.id beside it and no --seed.
    let out_dir = d.path().join("bad");
    let o = run_cmd(
        &["robustness"],
        &[
            ("--policy", &d.path().join("nope.policy")),
            ("--out", &out_dir),
        ],
    );
    assert_eq!(o.status.code(), Some(2));
    let lone = d.path().join("lone");
    std::fs::create_dir(&lone).unwrap();
    std::fs::copy(&policy, lone.join("ckpt-8.policy")).unwrap();
    let o = run_cmd(
        &["robustness", "--spec", "bench-spec/ci-ppo.toml"],
        &[
            ("--policy", &lone.join("ckpt-8.policy")),
            ("--out", &out_dir),
        ],
    );
    assert_eq!(
        o.status.code(),
        Some(2),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(String::from_utf8_lossy(&o.stderr).contains("--seed"));
    assert!(!out_dir.exists());
}
