//! `ductbench export --format c`: the exported C acts as the Rust policy, bit for bit; it fits
//! the Crazyflie's Cortex-M4F; bad input exits 2 and writes nothing.
//!
//! Needs a host C compiler (`cc`) and, for the size check, `arm-none-eabi-gcc` (installed by
//! `.ci/install-arm-gcc`); each part says SKIP and why when its tool is missing, and fails
//! instead under `CI=true`.

use ductbench::base::seed::{stream, Component};
use ductbench::learn::policy::MeanPolicy;
use ductbench::learn::scaler::RunningStandardScaler;
use ductbench::nn::shape::MlpShape;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

const BIN: &str = env!("CARGO_BIN_EXE_ductbench");
const OBS: usize = 20;
const ACT: usize = 4;
const ROWS: usize = 1000;

/// A policy of the paper's size with a non-trivial scaler, drawn from a test stream.
fn policy(tanh: bool) -> MeanPolicy {
    let actor = MlpShape::new(&[OBS, 256, 128, ACT]);
    let mut s = stream(7, Component::Test, 1, 0);
    let mut params = actor.init(&mut s);
    // Larger output weights than the initialisation's, so clipping and tanh both matter.
    let n = params.len();
    for p in &mut params[n - (128 * ACT + ACT)..] {
        *p *= 8.0;
    }
    let mut scaler = RunningStandardScaler::new(OBS);
    for j in 0..OBS {
        scaler.mean[j] = s.range(-0.5, 0.5);
        scaler.var[j] = s.range(0.01, 2.0);
    }
    scaler.count = 1e6;
    MeanPolicy {
        actor,
        params,
        scaler: Some(scaler),
        log_std: vec![0.0; ACT],
        tanh,
    }
}

/// Observations from a seed stream: in range mostly, some far out of range, a few NaN and ±∞.
fn observations() -> Vec<f32> {
    let mut s = stream(11, Component::Test, 2, 0);
    (0..ROWS * OBS)
        .map(|i| match i % 997 {
            5 => f32::NAN,
            6 => f32::INFINITY,
            7 => f32::NEG_INFINITY,
            _ if i % 13 == 0 => s.range_f32(-30.0, 30.0),
            _ => s.range_f32(-1.2, 1.2),
        })
        .collect()
}

/// The env's clip (NaN → 0, then [−1, 1]).
fn clip(v: f32) -> f32 {
    if v.is_nan() {
        0.0
    } else {
        v.clamp(-1.0, 1.0)
    }
}

fn rust_actions(p: &MeanPolicy, obs: &[f32]) -> Vec<f32> {
    let mut out = vec![0.0f32; ROWS * ACT];
    p.act(obs, &mut out);
    out.into_iter().map(clip).collect()
}

fn have(tool: &str) -> bool {
    Command::new(tool)
        .arg("--version")
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .is_ok_and(|s| s.success())
}

/// Saves `p` as `dir/run/ckpt-7.policy` beside a `checkpoints.csv` and exports it to
/// `dir/out`.
fn export(p: &MeanPolicy, dir: &Path) -> PathBuf {
    let run = dir.join("run");
    std::fs::create_dir_all(&run).unwrap();
    p.save(&run.join("ckpt-7.policy")).unwrap();
    std::fs::write(
        run.join("checkpoints.csv"),
        "checkpoint,env_steps,spec_hash,crate_version\n7,100,0123456789abcdef,0.1.0\n",
    )
    .unwrap();
    let out = dir.join("out");
    let o = Command::new(BIN)
        .args(["export", "--format", "c", "--policy"])
        .arg(run.join("ckpt-7.policy"))
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    out
}

const HARNESS: &str = r#"
#include <stdio.h>
#include "ductbench_policy.h"
int main(void) {
    float obs[DUCTBENCH_POLICY_OBS_DIM], act[DUCTBENCH_POLICY_ACT_DIM];
    while (fread(obs, sizeof obs, 1, stdin) == 1) {
        ductbench_policy_eval(obs, act);
        fwrite(act, sizeof act, 1, stdout);
    }
    return 0;
}
"#;

/// The flags of both compilers: C99, no contraction of `a*b+c` (the export's contract), every
/// warning an error.
const C_FLAGS: [&str; 6] = [
    "-std=c99",
    "-O2",
    "-ffp-contract=off",
    "-Wall",
    "-Wextra",
    "-Werror",
];

/// Asserts that a compiler run succeeded, showing its messages if not.
fn compiled(cc: &std::process::Output) {
    assert!(
        cc.status.success(),
        "{}",
        String::from_utf8_lossy(&cc.stderr)
    );
}

/// Compiles the export with the host `cc` and runs it on `obs`.
fn c_actions(out: &Path, obs: &[f32]) -> Vec<f32> {
    std::fs::write(out.join("harness.c"), HARNESS).unwrap();
    let exe = out.join("harness");
    let cc = Command::new("cc")
        .args(C_FLAGS)
        .arg(out.join("harness.c"))
        .arg(out.join("ductbench_policy.c"))
        .arg("-I")
        .arg(out)
        .arg("-o")
        .arg(&exe)
        .arg("-lm")
        .output()
        .unwrap();
    compiled(&cc);
    let mut child = Command::new(&exe)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let bytes: Vec<u8> = obs.iter().flat_map(|x| x.to_le_bytes()).collect();
    {
        use std::io::Write;
        child.stdin.take().unwrap().write_all(&bytes).unwrap();
    }
    let o = child.wait_with_output().unwrap();
    assert!(o.status.success());
    o.stdout
        .chunks_exact(4)
        .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
        .collect()
}

/// A tool the test needs is missing: SKIP with the reason, except under `CI=true`, where
/// `.ci/run` installs every tool these tests use, so its absence fails the test.
fn skip_or_fail(why: &str) {
    if std::env::var("CI").is_ok_and(|v| v == "true") {
        panic!("{why}; under CI=true the project's scripts install it, so this fails");
    }
    eprintln!("SKIP: {why}");
}

/// Exports `policy(tanh)`, runs it in Rust and in C on the same observations: (temp dir, out
/// folder, Rust actions, C actions); `None` (and a SKIP line) without a host C compiler.
fn both(tanh: bool) -> Option<(tempfile::TempDir, PathBuf, Vec<f32>, Vec<f32>)> {
    if !have("cc") {
        skip_or_fail("no host C compiler (cc) to build the exported policy");
        return None;
    }
    let dir = tempfile::tempdir().unwrap();
    let p = policy(tanh);
    let out = export(&p, dir.path());
    let obs = observations();
    let (want, got) = (rust_actions(&p, &obs), c_actions(&out, &obs));
    assert_eq!(got.len(), want.len());
    Some((dir, out, want, got))
}

#[test]
fn exported_c_gives_the_rust_policys_actions_bit_for_bit() {
    let Some((_dir, out, want, got)) = both(false) else {
        return;
    };
    let header = std::fs::read_to_string(out.join("ductbench_policy.h")).unwrap();
    for needle in [
        "checkpoint:  7",
        "spec hash:   0123456789abcdef",
        "20 -> 256 -> 128 -> 4",
        "void ductbench_policy_eval(const float obs[20], float action[4]);",
        "previous action",
    ] {
        assert!(header.contains(needle), "header lacks {needle:?}");
    }
    // The app template and its copy of the policy.
    for f in [
        "crazyflie-app/Makefile",
        "crazyflie-app/Kbuild",
        "crazyflie-app/app-config",
        "crazyflie-app/src/Kbuild",
        "crazyflie-app/src/ductbench_app.c",
    ] {
        assert!(out.join(f).is_file(), "{f}");
    }
    assert_eq!(
        std::fs::read(out.join("crazyflie-app/src/ductbench_policy.c")).unwrap(),
        std::fs::read(out.join("ductbench_policy.c")).unwrap()
    );
    let makefile = std::fs::read_to_string(out.join("crazyflie-app/Makefile")).unwrap();
    assert!(makefile.contains("tools/make/oot.mk") && makefile.contains("-ffp-contract=off"));

    let differ = got
        .iter()
        .zip(&want)
        .filter(|(a, b)| a.to_bits() != b.to_bits())
        .count();
    assert_eq!(differ, 0, "{differ} of {} actions differ", want.len());
    // The cases reach both clip bounds, NaN observations (→ 0) and the interior.
    let count = |f: &dyn Fn(f32) -> bool| want.iter().filter(|&&a| f(a)).count();
    assert!(count(&|a| a == 1.0) > 0 && count(&|a| a == -1.0) > 0);
    assert!(count(&|a| a.abs() < 1.0) > want.len() / 4);
}

/// A tanh-squashed actor goes through C's double `tanh`, which may differ from `libm`'s by its
/// last ulp; rounded to float that is at most one f32 ulp.
#[test]
fn exported_tanh_policy_is_within_one_f32_ulp() {
    let Some((_dir, _out, want, got)) = both(true) else {
        return;
    };
    for (a, b) in got.iter().zip(&want) {
        let d = (a.to_bits() as i64 - b.to_bits() as i64).abs();
        assert!(d <= 1, "{a} vs {b}");
    }
}

/// The paper's network on the Cortex-M4F (`-mcpu=cortex-m4 -mfpu=fpv4-sp-d16
/// -mfloat-abi=hard -O2`): flash (text + read-only data) and RAM (data + bss) from
/// `arm-none-eabi-size`, against the STM32F405's 1 MB flash and 192 KB RAM.
#[test]
fn exported_policy_fits_the_crazyflie_cortex_m4() {
    if !have("arm-none-eabi-gcc") || !have("arm-none-eabi-size") {
        skip_or_fail(
            "arm-none-eabi-gcc not installed (.ci/install-arm-gcc installs Debian's \
             gcc-arm-none-eabi)",
        );
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let out = export(&policy(false), dir.path());
    let obj = out.join("ductbench_policy.o");
    let cc = Command::new("arm-none-eabi-gcc")
        .args([
            "-mcpu=cortex-m4",
            "-mthumb",
            "-mfpu=fpv4-sp-d16",
            "-mfloat-abi=hard",
            "-c",
        ])
        .args(C_FLAGS)
        .arg(out.join("ductbench_policy.c"))
        .arg("-o")
        .arg(&obj)
        .output()
        .unwrap();
    compiled(&cc);
    let size = Command::new("arm-none-eabi-size")
        .arg(&obj)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&size.stdout);
    let row: Vec<u64> = text
        .lines()
        .nth(1)
        .unwrap()
        .split_whitespace()
        .take(3)
        .map(|x| x.parse().unwrap())
        .collect();
    let (flash, ram) = (row[0] + row[1], row[1] + row[2]);
    eprintln!(
        "Cortex-M4F: text {} data {} bss {}: flash {flash} B, static RAM {ram} B",
        row[0], row[1], row[2]
    );
    // The weights alone: 38 788 f32 = 155 152 bytes.
    let params = policy(false).params.len() as u64 * 4;
    assert!(flash >= params, "the weights must be in flash");
    assert!(
        flash <= 256 * 1024,
        "flash {flash} B: more than a quarter of 1 MB"
    );
    assert!(ram <= 16 * 1024, "static RAM {ram} B");
    // The hardware FMA, not a library call.
    let dis = Command::new("arm-none-eabi-objdump")
        .arg("-d")
        .arg(&obj)
        .output();
    if let Ok(d) = dis {
        let asm = String::from_utf8_lossy(&d.stdout);
        assert!(asm.contains("vfma.f32"), "no vfma.f32 in the object");
        assert!(!asm.contains("<fmaf>"), "fmaf called as a function");
    }
}

fn fails_with_2(args: &[&std::ffi::OsStr]) -> String {
    let o = Command::new(BIN).arg("export").args(args).output().unwrap();
    assert_eq!(
        o.status.code(),
        Some(2),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8_lossy(&o.stderr).into_owned()
}

#[test]
fn bad_input_exits_2_and_writes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let out = d.join("out");
    // Not a policy file.
    std::fs::write(d.join("notes.policy"), b"hello").unwrap();
    let e = fails_with_2(&[
        "--policy".as_ref(),
        d.join("notes.policy").as_os_str(),
        "--out".as_ref(),
        out.as_os_str(),
    ]);
    assert!(e.contains("notes.policy"), "{e}");
    // A damaged one (one byte flipped: the checksum fails).
    let p = d.join("ckpt-1.policy");
    policy(false).save(&p).unwrap();
    let mut bytes = std::fs::read(&p).unwrap();
    bytes[100] ^= 1;
    std::fs::write(&p, &bytes).unwrap();
    fails_with_2(&[
        "--policy".as_ref(),
        p.as_os_str(),
        "--out".as_ref(),
        out.as_os_str(),
    ]);
    // A missing one.
    fails_with_2(&[
        "--policy".as_ref(),
        d.join("missing.policy").as_os_str(),
        "--out".as_ref(),
        out.as_os_str(),
    ]);
    assert!(!out.exists(), "nothing may be written");
    // An --out that is a file.
    policy(false).save(&p).unwrap();
    std::fs::write(d.join("file"), b"x").unwrap();
    let e = fails_with_2(&[
        "--policy".as_ref(),
        p.as_os_str(),
        "--out".as_ref(),
        d.join("file").as_os_str(),
    ]);
    assert!(e.contains("--out"), "{e}");
    assert_eq!(std::fs::read(d.join("file")).unwrap(), b"x");
    // An unknown format.
    let e = fails_with_2(&[
        "--policy".as_ref(),
        p.as_os_str(),
        "--format".as_ref(),
        "onnx".as_ref(),
        "--out".as_ref(),
        out.as_os_str(),
    ]);
    assert!(e.contains("onnx"), "{e}");
    assert!(!out.exists());
}
