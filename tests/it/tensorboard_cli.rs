//! `train --tensorboard`: the event files hold train.csv's and checkpoints.csv's cells as f32,
//! under the skrl tags, at step env_steps; a refused run writes none.

use ductbench::experiment::tensorboard::{eval_tag, read_records, train_tag, Event};
use std::path::Path;
use std::process::Command;

fn train(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_ductbench"))
        .arg("train")
        .args(args)
        .output()
        .expect("the binary runs")
}

/// `(tag, step, value bits)` of every scalar in the event files of `dir`.
fn scalars(dir: &Path) -> Vec<(String, i64, u32)> {
    let files: Vec<_> = std::fs::read_dir(dir).unwrap().flatten().collect();
    assert_eq!(files.len(), 1, "one event file");
    let bytes = std::fs::read(files[0].path()).unwrap();
    let events: Vec<Event> = read_records(&bytes)
        .unwrap()
        .iter()
        .map(|r| Event::decode(r).unwrap())
        .collect();
    assert_eq!(events[0].file_version, "brain.Event:2");
    events
        .into_iter()
        .flat_map(|e| {
            e.scalars
                .into_iter()
                .map(move |(t, v)| (t, e.step, v.to_bits()))
        })
        .collect()
}

/// What the files must hold for `csv`, in row order then column order.
fn expected(csv: &str, tag: impl Fn(&str) -> Option<String>) -> Vec<(String, i64, u32)> {
    let mut lines = csv.lines();
    let cols: Vec<&str> = lines.next().unwrap().split(',').collect();
    let at = cols.iter().position(|c| *c == "env_steps").unwrap();
    let mut out = Vec::new();
    for line in lines {
        let cells: Vec<&str> = line.split(',').collect();
        for (c, cell) in cols.iter().zip(&cells) {
            if let Some(t) = tag(c) {
                let v = cell.parse::<f64>().unwrap() as f32;
                out.push((t, cells[at].parse().unwrap(), v.to_bits()));
            }
        }
    }
    out
}

#[test]
fn event_files_hold_the_csv_cells_and_a_refused_run_writes_none() {
    for (spec, sac) in [
        ("bench-spec/ci-ppo.toml", false),
        ("bench-spec/ci-sac.toml", true),
    ] {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("run");
        let o = out.to_str().unwrap();
        let r = train(&[
            "--spec",
            spec,
            "--seed",
            "3",
            "--out",
            o,
            "--quiet",
            "--tensorboard",
        ]);
        assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
        let train_csv = std::fs::read_to_string(out.join("train.csv")).unwrap();
        let evals = std::fs::read_to_string(out.join("checkpoints.csv")).unwrap();
        let mut want = expected(&train_csv, |c| train_tag(c, sac).map(str::to_string));
        want.extend(expected(&evals, eval_tag));
        let got = scalars(&out.join("tb"));
        // The mirror writes train rows and checkpoint rows as it finds them: compare per tag.
        let by_tag = |v: &[(String, i64, u32)], t: &str| -> Vec<(i64, u32)> {
            v.iter().filter(|x| x.0 == t).map(|x| (x.1, x.2)).collect()
        };
        let mut tags: Vec<&String> = want.iter().map(|x| &x.0).collect();
        tags.dedup();
        assert!(tags.iter().any(|t| t.as_str() == "Loss / Policy loss"));
        assert!(tags.iter().any(|t| t.as_str() == "Eval / finish_rate"));
        assert_eq!(got.len(), want.len());
        for t in tags {
            assert_eq!(by_tag(&got, t), by_tag(&want, t), "{spec}: {t}");
        }
        // Another seed into this run's folder is refused (exit 2) and writes no event file.
        let tb = dir.path().join("tb-refused");
        let r = train(&[
            "--spec",
            spec,
            "--seed",
            "4",
            "--out",
            o,
            "--quiet",
            "--tensorboard",
            tb.to_str().unwrap(),
        ]);
        assert_eq!(r.status.code(), Some(2));
        assert!(!tb.exists());
    }
}
