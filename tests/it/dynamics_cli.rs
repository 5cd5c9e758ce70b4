//! `ductbench dynamics`: golden trajectories, round-trips and input errors.
//!
//! Golden files (tests/data/dynamics/): `actions.csv` (200 steps, row 5 out of range to test
//! clipping), `genesis.toml` → `genesis.csv` (the defaults), `euler.toml` → `euler.csv` (the
//! legacy Euler model without damping), `rk4-effects.toml` + `walls.csv` → `rk4-effects.csv`
//! (RK4, motor lag, drag, wall effect). They are compared byte for byte. To regenerate them
//! deliberately (only when the dynamics are meant to change; say why in the commit), run from
//! the repository root:
//!
//! ```text
//! cargo run --release -- dynamics --spec tests/data/dynamics/genesis.toml \
//!     --actions tests/data/dynamics/actions.csv --out tests/data/dynamics/genesis.csv
//! cargo run --release -- dynamics --spec tests/data/dynamics/euler.toml \
//!     --actions tests/data/dynamics/actions.csv --out tests/data/dynamics/euler.csv
//! cargo run --release -- dynamics --spec tests/data/dynamics/rk4-effects.toml \
//!     --actions tests/data/dynamics/actions.csv --walls tests/data/dynamics/walls.csv \
//!     --out tests/data/dynamics/rk4-effects.csv
//! ```

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

const BIN: &str = env!("CARGO_BIN_EXE_ductbench");

fn data(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data/dynamics")
        .join(name)
}

fn dynamics(args: &[&Path], flags: &[&str]) -> Output {
    let mut c = Command::new(BIN);
    c.arg("dynamics");
    for (f, a) in flags.iter().zip(args) {
        c.arg(f).arg(a);
    }
    c.output().expect("runs")
}

fn ok(out: &Output) {
    assert!(
        out.status.success(),
        "stderr: {}",
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn golden_trajectories_match_byte_for_byte() {
    let dir = tempfile::tempdir().unwrap();
    for name in ["genesis", "euler"] {
        let out = dir.path().join(format!("{name}.csv"));
        ok(&dynamics(
            &[&data(&format!("{name}.toml")), &data("actions.csv"), &out],
            &["--spec", "--actions", "--out"],
        ));
        assert!(
            std::fs::read(&out).unwrap() == std::fs::read(data(&format!("{name}.csv"))).unwrap(),
            "{name}.csv differs"
        );
    }
    let rk4 = dir.path().join("rk4.csv");
    ok(&dynamics(
        &[
            &data("rk4-effects.toml"),
            &data("actions.csv"),
            &data("walls.csv"),
            &rk4,
        ],
        &["--spec", "--actions", "--walls", "--out"],
    ));
    assert!(
        std::fs::read(&rk4).unwrap() == std::fs::read(data("rk4-effects.csv")).unwrap(),
        "rk4-effects.csv differs"
    );
}

#[test]
fn output_has_the_documented_header_and_one_row_per_step_plus_t0() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("o.csv");
    ok(&dynamics(
        &[&data("genesis.toml"), &data("actions.csv"), &out],
        &["--spec", "--actions", "--out"],
    ));
    let text = std::fs::read_to_string(&out).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(
        lines[0],
        "t,x,y,z,qw,qx,qy,qz,vx,vy,vz,wx,wy,wz,rpm0,rpm1,rpm2,rpm3,spec_hash,crate_version"
    );
    assert_eq!(lines.len(), 1 + 201);
    assert!(lines[1].starts_with("0.0000000000000000e0,0.0000000000000000e0,"));
    assert!(lines.iter().skip(1).all(|l| l.split(',').count() == 20));
    // Every row ends with the spec's hash and the crate version (SPEC §2).
    let spec = ductbench::experiment::spec::Spec::load(&data("genesis.toml")).unwrap();
    let tail = format!(",{},{}", spec.hash(), env!("CARGO_PKG_VERSION"));
    assert!(lines.iter().skip(1).all(|l| l.ends_with(&tail)));
    // Row 5's action (1.5, -1.2, 0, 1) is clipped: rotors at 1.8, 0.2, 1.0, 1.8 ω_hover.
    let rpm: Vec<f64> = lines[6]
        .split(',')
        .skip(14)
        .take(4)
        .map(|x| x.parse().unwrap())
        .collect();
    let hover = 14468.429183500699;
    assert_eq!(
        rpm,
        vec![
            hover + 0.8 * hover,
            hover - 0.8 * hover,
            hover,
            hover + 0.8 * hover
        ]
    );
}

/// A row of the output, fed back as the init state (with its rotor speeds), continues the
/// trajectory bit for bit: the 17-digit format round-trips.
#[test]
fn an_output_row_round_trips_as_init_state() {
    let dir = tempfile::tempdir().unwrap();
    let full = std::fs::read_to_string(data("rk4-effects.csv")).unwrap();
    let lines: Vec<&str> = full.lines().collect();
    let k = 120;
    let init = dir.path().join("init.csv");
    let row: Vec<&str> = lines[1 + k].split(',').collect();
    std::fs::write(
        &init,
        format!(
            "x,y,z,qw,qx,qy,qz,vx,vy,vz,wx,wy,wz,rpm0,rpm1,rpm2,rpm3\n{}\n",
            row[1..18].join(",")
        ),
    )
    .unwrap();
    let acts = std::fs::read_to_string(data("actions.csv")).unwrap();
    let alines: Vec<&str> = acts.lines().collect();
    let rest = dir.path().join("rest.csv");
    std::fs::write(
        &rest,
        format!("{}\n{}\n", alines[0], alines[1 + k..].join("\n")),
    )
    .unwrap();
    let out = dir.path().join("o.csv");
    ok(&dynamics(
        &[
            &data("rk4-effects.toml"),
            &rest,
            &init,
            &data("walls.csv"),
            &out,
        ],
        &["--spec", "--actions", "--init", "--walls", "--out"],
    ));
    let got = std::fs::read_to_string(&out).unwrap();
    let state_cols = |l: &str| l.split(',').skip(1).collect::<Vec<_>>().join(",");
    for (i, l) in got.lines().skip(1).enumerate() {
        assert_eq!(state_cols(l), state_cols(lines[1 + k + i]), "row {i}");
    }
    assert_eq!(got.lines().count(), lines.len() - k);
}

#[test]
fn explicit_default_init_equals_the_default() {
    let dir = tempfile::tempdir().unwrap();
    let init = dir.path().join("init.csv");
    std::fs::write(
        &init,
        "x,y,z,qw,qx,qy,qz,vx,vy,vz,wx,wy,wz\n0,0,0,1,0,0,0,0,0,0,0,0,0\n",
    )
    .unwrap();
    let (a, b) = (dir.path().join("a.csv"), dir.path().join("b.csv"));
    ok(&dynamics(
        &[&data("genesis.toml"), &data("actions.csv"), &a],
        &["--spec", "--actions", "--out"],
    ));
    ok(&dynamics(
        &[&data("genesis.toml"), &data("actions.csv"), &init, &b],
        &["--spec", "--actions", "--init", "--out"],
    ));
    assert_eq!(std::fs::read(a).unwrap(), std::fs::read(b).unwrap());
}

#[test]
fn help_documents_the_formats() {
    let out = Command::new(BIN)
        .args(["dynamics", "--help"])
        .output()
        .unwrap();
    ok(&out);
    let text = String::from_utf8_lossy(&out.stdout);
    for needle in [
        "--spec",
        "--actions",
        "--init",
        "--out",
        "a0,a1,a2,a3",
        "t,x,y,z,qw",
        "rpm",
    ] {
        assert!(text.contains(needle), "help lacks {needle}: {text}");
    }
}

/// Each bad input: exit code 2, a message naming the file (and line/column), no output file.
#[test]
fn bad_inputs_exit_2_with_file_row_and_column_and_no_output() {
    let dir = tempfile::tempdir().unwrap();
    let write = |name: &str, text: &str| {
        let p = dir.path().join(name);
        std::fs::write(&p, text).unwrap();
        p
    };
    let good_init = write(
        "good_init.csv",
        "x,y,z,qw,qx,qy,qz,vx,vy,vz,wx,wy,wz\n0,0,1,1,0,0,0,0,0,0,0,0,0\n",
    );
    let cases: Vec<(PathBuf, PathBuf, Vec<&str>)> = vec![
        (
            dir.path().join("missing.csv"),
            good_init.clone(),
            vec!["missing.csv"],
        ),
        (
            write("hdr.csv", "a0,a1,a2,a4\n0,0,0,0\n"),
            good_init.clone(),
            vec!["hdr.csv", "line 1", "a0,a1,a2,a3"],
        ),
        (
            write("empty.csv", ""),
            good_init.clone(),
            vec!["empty.csv", "header"],
        ),
        (
            write("nan.csv", "a0,a1,a2,a3\n0,0,0,0\n0.1,abc,0,0\n"),
            good_init.clone(),
            vec!["nan.csv", "line 3", "column 2", "a1", "abc"],
        ),
        (
            write("inf.csv", "a0,a1,a2,a3\n0,0,0,inf\n"),
            good_init.clone(),
            vec!["inf.csv", "line 2", "column 4"],
        ),
        (
            write("cols.csv", "a0,a1,a2,a3\n0,0,0,0\n0,0,0\n"),
            good_init.clone(),
            vec!["cols.csv", "line 3", "3 columns", "expected 4"],
        ),
        (
            data("actions.csv"),
            write(
                "qbad.csv",
                "x,y,z,qw,qx,qy,qz,vx,vy,vz,wx,wy,wz\n0,0,1,2,0,0,0,0,0,0,0,0,0\n",
            ),
            vec!["qbad.csv", "quaternion"],
        ),
        (
            data("actions.csv"),
            write("rows.csv", "x,y,z,qw,qx,qy,qz,vx,vy,vz,wx,wy,wz\n"),
            vec!["rows.csv", "exactly 1"],
        ),
        (
            data("actions.csv"),
            write("ihdr.csv", "x,y,z\n0,0,0\n"),
            vec!["ihdr.csv", "line 1"],
        ),
        (
            data("actions.csv"),
            write(
                "ival.csv",
                "x,y,z,qw,qx,qy,qz,vx,vy,vz,wx,wy,wz\n0,0,1,1,0,0,0,0,0,0,0,zz,0\n",
            ),
            vec!["ival.csv", "line 2", "column 12", "wy"],
        ),
    ];
    for (actions, init, needles) in cases {
        let out_path = dir.path().join("out.csv");
        let out = dynamics(
            &[&data("genesis.toml"), &actions, &init, &out_path],
            &["--spec", "--actions", "--init", "--out"],
        );
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{needles:?}: {err}");
        for n in &needles {
            assert!(err.contains(n), "message lacks `{n}`: {err}");
        }
        assert!(!out_path.exists(), "{needles:?}: output written");
    }
    // A missing spec, too.
    let out_path = dir.path().join("out.csv");
    let out = dynamics(
        &[
            &dir.path().join("nospec.toml"),
            &data("actions.csv"),
            &out_path,
        ],
        &["--spec", "--actions", "--out"],
    );
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("nospec.toml"));
    assert!(!out_path.exists());
}
