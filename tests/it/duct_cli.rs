//! `ductbench duct` end to end: each format written; each bad input exits 2 with a message and
//! writes no file.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_ductbench"))
}

fn paper_spec() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("bench-spec/paper-ppo.toml")
}

fn duct(spec: &Path, seed: &str, index: &str, format: &str, out: &Path) -> Output {
    bin()
        .args(["duct", "--spec"])
        .arg(spec)
        .args([
            "--seed", seed, "--index", index, "--format", format, "--out",
        ])
        .arg(out)
        .output()
        .expect("runs")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

#[test]
fn writes_json() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("sub/duct.json");
    let o = duct(&paper_spec(), "1", "0", "json", &out);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = std::fs::read_to_string(&out).unwrap();
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    for key in [
        "spec_hash",
        "seed",
        "index",
        "side_m",
        "segments",
        "waypoints",
    ] {
        assert!(v.get(key).is_some(), "missing {key}");
    }
    assert_eq!(v["seed"], 1);
    assert_eq!(v["index"], 0);
    assert_eq!(v["side_m"], 0.5);
    assert_eq!(v["segments"].as_array().unwrap().len(), 7);
    assert_eq!(v["waypoints"].as_array().unwrap().len(), 7);
    for s in v["segments"].as_array().unwrap() {
        for key in ["start", "end", "dir", "u", "w"] {
            assert_eq!(s[key].as_array().unwrap().len(), 3, "{key}");
        }
    }
    let spec = ductbench::experiment::spec::Spec::load(&paper_spec()).unwrap();
    assert_eq!(v["spec_hash"], spec.hash());
    let rec: ductbench::sim::duct::DuctRecord = serde_json::from_str(&text).unwrap();
    assert_eq!(rec.segments.len(), 7);
    // no temporary file left behind
    assert!(no_tmp(&dir.path().join("sub")));
}

#[test]
fn same_seed_byte_identical_different_seed_or_index_differs() {
    let dir = tempfile::tempdir().unwrap();
    let run = |seed: &str, index: &str, name: &str| {
        let out = dir.path().join(name);
        let o = duct(&paper_spec(), seed, index, "json", &out);
        assert!(o.status.success(), "{}", stderr(&o));
        std::fs::read(out).unwrap()
    };
    let a = run("5", "2", "a.json");
    let b = run("5", "2", "b.json");
    assert_eq!(a, b);
    let segs = |bytes: &[u8]| {
        serde_json::from_slice::<serde_json::Value>(bytes).unwrap()["segments"].clone()
    };
    assert_ne!(segs(&a), segs(&run("6", "2", "c.json")));
    assert_ne!(segs(&a), segs(&run("5", "3", "d.json")));
}

/// Balanced tags: every `<x ...>` closed by `</x>` in order, self-closing tags skipped.
fn balanced(xml: &str) -> bool {
    let mut stack: Vec<String> = Vec::new();
    let mut rest = xml;
    while let Some(i) = rest.find('<') {
        let j = match rest[i..].find('>') {
            Some(j) => i + j,
            None => return false,
        };
        let tag = &rest[i + 1..j];
        if let Some(name) = tag.strip_prefix('/') {
            if stack.pop().as_deref() != Some(name.trim()) {
                return false;
            }
        } else if !tag.ends_with('/') && !tag.starts_with('?') && !tag.starts_with('!') {
            stack.push(tag.split_whitespace().next().unwrap_or("").to_string());
        }
        rest = &rest[j + 1..];
    }
    stack.is_empty()
}

#[test]
fn writes_svg() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("duct.svg");
    let o = duct(&paper_spec(), "1", "3", "svg", &out);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = std::fs::read_to_string(&out).unwrap();
    assert!(text.starts_with("<svg"));
    assert!(text.trim_end().ends_with("</svg>"));
    assert!(balanced(&text), "unbalanced SVG");
    assert!(text.contains("top view") && text.contains("side view"));
    assert!(text.contains(">7</text>"), "numbered waypoints");
    assert!(!balanced("<svg><g></svg>"));
}

#[test]
fn svg_overlay_is_drawn() {
    let spec = ductbench::sim::duct::DuctSpec::default();
    let d = ductbench::sim::duct::Duct::for_index(&spec, 1, 0).unwrap();
    let pts: Vec<_> = (0..50)
        .map(|k| d.centerline_point(k as f64 * 0.1).0)
        .collect();
    let vals: Vec<f64> = (0..50).map(|k| k as f64 * 0.02).collect();
    let o = ductbench::experiment::svg::Overlay {
        points: &pts,
        values: &vals,
    };
    let svg = ductbench::experiment::svg::duct_svg(&d, &Default::default(), &[o]);
    assert!(balanced(&svg));
    assert!(svg.contains(&ductbench::experiment::svg::ramp(0.0)) && svg.contains("speed, m/s"));
    assert_eq!(
        svg,
        ductbench::experiment::svg::duct_svg(&d, &Default::default(), &[o])
    );
}

#[test]
fn writes_obj() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("duct.obj");
    let o = duct(&paper_spec(), "2", "0", "obj", &out);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = std::fs::read_to_string(&out).unwrap();
    let v = text.lines().filter(|l| l.starts_with("v ")).count();
    let f: Vec<&str> = text.lines().filter(|l| l.starts_with("f ")).collect();
    assert_eq!(v, 4 * 8 + 8, "4 corners per joint plus the centerline");
    assert_eq!(f.len(), 4 * 7, "4 wall quads per segment");
    for face in f {
        for idx in face.split_whitespace().skip(1) {
            let k: usize = idx.parse().unwrap();
            assert!(k >= 1 && k <= v);
        }
    }
    assert!(text.lines().any(|l| l.starts_with("l ")));
}

fn assert_bad(o: &Output, out: &Path, needles: &[&str]) {
    assert_eq!(o.status.code(), Some(2), "stderr: {}", stderr(o));
    let e = stderr(o);
    for n in needles {
        assert!(e.contains(n), "message {e:?} lacks {n:?}");
    }
    assert!(!out.exists(), "output written despite bad input");
    assert!(out.parent().is_none_or(no_tmp));
}

/// No `*.tmp` file in `dir` (a missing folder has none).
fn no_tmp(dir: &Path) -> bool {
    std::fs::read_dir(dir).map_or(true, |rd| {
        rd.flatten()
            .all(|e| !e.file_name().to_string_lossy().ends_with(".tmp"))
    })
}

#[test]
fn missing_spec_file() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("d.json");
    let spec = dir.path().join("nope.toml");
    assert_bad(&duct(&spec, "1", "0", "json", &out), &out, &["nope.toml"]);
}

fn write_spec(dir: &Path, text: &str) -> PathBuf {
    let p = dir.join("spec.toml");
    std::fs::write(&p, text).unwrap();
    p
}

#[test]
fn toml_syntax_error() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("d.json");
    let spec = write_spec(dir.path(), "name = \"x\"\n[duct\nside_m = 0.5\n");
    assert_bad(&duct(&spec, "1", "0", "json", &out), &out, &["spec.toml"]);
}

#[test]
fn unknown_field() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("d.json");
    let spec = write_spec(dir.path(), "name = \"x\"\n[duct]\nsides_m = 0.5\n");
    assert_bad(
        &duct(&spec, "1", "0", "json", &out),
        &out,
        &["spec.toml", "sides_m"],
    );
}

#[test]
fn value_out_of_range() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("d.json");
    let spec = write_spec(dir.path(), "name = \"x\"\n[duct]\nmax_turn_deg = 120.0\n");
    assert_bad(
        &duct(&spec, "1", "0", "json", &out),
        &out,
        &["spec.toml", "duct.max_turn_deg", "allowed"],
    );
}

#[test]
fn bad_format() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("d.png");
    assert_bad(
        &duct(&paper_spec(), "1", "0", "png", &out),
        &out,
        &["png", "json", "svg", "obj"],
    );
}

#[test]
fn bad_index_and_seed() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("d.json");
    assert_bad(
        &duct(&paper_spec(), "1", "70000", "json", &out),
        &out,
        &["70000"],
    );
    assert_bad(&duct(&paper_spec(), "-3", "0", "json", &out), &out, &["-3"]);
}

#[test]
fn impossible_duct_is_bad_input() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("d.json");
    let spec = write_spec(
        dir.path(),
        "name = \"x\"\n[duct]\nseparation_factor = 10.0\nsegment_length_m = [0.5, 0.5]\nmax_redraws = 5\n",
    );
    assert_bad(
        &duct(&spec, "1", "0", "json", &out),
        &out,
        &["spec.toml", "no valid duct"],
    );
}

#[test]
fn help_names_formats() {
    let o = bin().args(["duct", "--help"]).output().unwrap();
    let s = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success());
    for n in [
        "--spec", "--seed", "--index", "--format", "--out", "json", "svg", "obj",
    ] {
        assert!(s.contains(n), "{n}");
    }
}
