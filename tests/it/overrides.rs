//! `--set section.field=value`: applied before validation, covered by the spec hash, written
//! into the run folder's spec.toml; every bad override exits 2, names its key and writes
//! nothing.

use ductbench::experiment::spec::Spec;
use std::path::Path;
use std::process::Command;

const BIN: &str = env!("CARGO_BIN_EXE_ductbench");

fn ci_ppo() -> &'static Path {
    Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/bench-spec/ci-ppo.toml"
    ))
}

fn sets(s: &[&str]) -> Vec<String> {
    s.iter().map(|x| x.to_string()).collect()
}

#[test]
fn an_override_changes_the_field_and_the_hash_and_the_file_value_keeps_it() {
    let plain = Spec::load(ci_ppo()).unwrap();
    let has = format!("env.episode_steps={}", plain.env.episode_steps);
    let same = Spec::load_with(ci_ppo(), &sets(&[&has])).unwrap();
    assert_eq!(
        same.hash(),
        plain.hash(),
        "setting the value it has changes nothing"
    );
    let o = Spec::load_with(
        ci_ppo(),
        &sets(&[
            "env.episode_steps=1500",
            "env.target_speed_m_s = 1.5",
            "env.heading=velocity",
            "ppo.checkpoints=[1, 2]",
            "env.episode_steps=1400",
        ]),
    )
    .unwrap();
    assert_eq!(o.env.episode_steps, 1400, "the later override wins");
    assert_eq!(o.env.target_speed_m_s, 1.5);
    assert_eq!(o.env.heading, ductbench::flight::spec::Heading::Velocity);
    assert_eq!(o.ppo.checkpoints, vec![1, 2]);
    assert_ne!(o.hash(), plain.hash());
    // The same spec written out in full hashes the same.
    let text = toml::to_string(&o).unwrap();
    let back = Spec::from_toml(&text, Path::new("back.toml")).unwrap();
    assert_eq!(back.hash(), o.hash());
}

#[test]
fn each_kind_of_bad_override_is_an_error_naming_its_key() {
    for (set, key, says) in [
        (
            "env.episode_step=100",
            "--set env.episode_step",
            "unknown key",
        ),
        ("nosuch.x=1", "--set nosuch.x", "unknown key"),
        (
            "env.episode_steps=abc",
            "--set env.episode_steps",
            "invalid type",
        ),
        ("env.episode_steps=0", "env.episode_steps", "allowed"),
        ("env.start_speed_m_s=-1", "env.start_speed_m_s", "allowed"),
        (
            "env.episode_steps",
            "--set env.episode_steps",
            "section.field=value",
        ),
        ("env=3", "--set env", "is a section"),
        (
            "env.heading=sideways",
            "--set env.heading",
            "toward_waypoint",
        ),
        ("name.x=1", "--set name.x", "not a section"),
    ] {
        let e = Spec::load_with(ci_ppo(), &sets(&[set])).unwrap_err();
        let m = e.to_string();
        assert!(m.contains(key) && m.contains(says), "{set}: {m}");
        assert_eq!(e.exit_code(), 2, "{set}");
    }
}

#[test]
fn train_with_an_override_records_it_and_bad_ones_exit_2_writing_nothing() {
    let d = tempfile::tempdir().unwrap();
    let out = d.path().join("run");
    let st = Command::new(BIN)
        .args([
            "train",
            "--quiet",
            "--threads",
            "1",
            "--seed",
            "3",
            "--spec",
        ])
        .arg(ci_ppo())
        .args(["--set", "env.episode_steps=77", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(
        st.status.success(),
        "{}",
        String::from_utf8_lossy(&st.stderr)
    );
    let written = std::fs::read_to_string(out.join("spec.toml")).unwrap();
    let eff = Spec::from_toml(&written, Path::new("spec.toml")).unwrap();
    assert_eq!(eff.env.episode_steps, 77);
    let hash = Spec::load_with(ci_ppo(), &sets(&["env.episode_steps=77"]))
        .unwrap()
        .hash();
    assert_eq!(eff.hash(), hash);
    let ck = std::fs::read_to_string(out.join("checkpoints.csv")).unwrap();
    assert!(
        ck.lines().nth(1).unwrap().contains(&hash),
        "rows carry the override's hash"
    );

    for (cmd, extra) in [
        ("train", vec!["--seed", "3"]),
        ("fly", vec!["--seed", "3"]),
        ("duct", vec!["--seed", "3", "--format", "json"]),
    ] {
        for bad in [
            "env.nope=1",
            "env.episode_steps=x",
            "env.episode_steps=0",
            "env",
        ] {
            let target = d.path().join(format!("bad-{cmd}"));
            let o = Command::new(BIN)
                .arg(cmd)
                .args(&extra)
                .arg("--spec")
                .arg(ci_ppo())
                .args(["--set", bad, "--out"])
                .arg(&target)
                .output()
                .unwrap();
            assert_eq!(o.status.code(), Some(2), "{cmd} --set {bad}");
            let err = String::from_utf8_lossy(&o.stderr);
            let key = bad.split('=').next().unwrap();
            assert!(err.contains(key), "{cmd} --set {bad}: {err}");
            assert!(
                !target.exists(),
                "{cmd} --set {bad} wrote {}",
                target.display()
            );
        }
    }
    let o = Command::new(BIN)
        .args([
            "reproduce",
            "--profile",
            "ci",
            "--set",
            "ppo.updates=-1",
            "--out",
        ])
        .arg(d.path().join("bad-reproduce"))
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("ppo.updates"));
    assert!(!d.path().join("bad-reproduce").exists());
}
