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
