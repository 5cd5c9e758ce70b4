//! The goldens guard every reported number: `verify --profile ci` passes on the committed
//! golden CSVs and fails, naming file, row and column, when one value moves; `reproduce` writes
//! a report whose tables match the CSVs it came from; an interrupted `reproduce` finishes with
//! the same bytes as an uninterrupted one.

use std::path::{Path, PathBuf};
use std::process::Command;

fn bin() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_ductbench"));
    c.current_dir(env!("CARGO_MANIFEST_DIR"));
    c
}

fn copy_dir(src: &Path, dst: &Path) {
    std::fs::create_dir_all(dst).unwrap();
    for e in std::fs::read_dir(src).unwrap() {
        let e = e.unwrap();
        let p = e.path();
        if p.is_dir() {
            copy_dir(&p, &dst.join(e.file_name()));
        } else {
            std::fs::copy(&p, dst.join(e.file_name())).unwrap();
        }
    }
}

#[test]
fn verify_passes_on_the_committed_goldens_and_fails_on_one_altered_value() {
    let o = bin().args(["verify", "--profile", "ci"]).output().unwrap();
    let out = String::from_utf8_lossy(&o.stdout);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "verify failed:\n{out}\n{err}");
    assert!(out.contains("golden files identical"), "{out}");

    // Alter one value of one golden file (a copy), then verify against the copy.
    let d = tempfile::tempdir().unwrap();
    let g = d.path().join("golden");
    copy_dir(&Path::new(env!("CARGO_MANIFEST_DIR")).join("golden"), &g);
    let f = g.join("ci-ppo/seed-20250822/checkpoints.csv");
    let text = std::fs::read_to_string(&f).unwrap();
    let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
    let header: Vec<&str> = lines[0].split(',').collect();
    let col = header.iter().position(|h| *h == "avg_deviation_m").unwrap();
    let mut cells: Vec<String> = lines[2].split(',').map(str::to_string).collect();
    cells[col] = format!("{}1", &cells[col][..cells[col].len() - 1]);
    lines[2] = cells.join(",");
    std::fs::write(&f, lines.join("\n") + "\n").unwrap();
    // And a stray file no run of the profile writes.
    let stray = g.join("ci-sac/seed-1/checkpoints.csv");
    std::fs::create_dir_all(stray.parent().unwrap()).unwrap();
    std::fs::write(&stray, "checkpoint\n").unwrap();
    let o = bin()
        .args(["verify", "--profile", "ci", "--golden"])
        .arg(&g)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("ci-ppo/seed-20250822/checkpoints.csv"),
        "{err}"
    );
    assert!(
        err.contains("row 3") && err.contains("`avg_deviation_m`"),
        "{err}"
    );
    assert!(err.contains("1 of "), "exactly one file differs: {err}");
    assert!(err.contains("1 unexpected file"), "{err}");
    assert!(
        err.contains("ci-sac/seed-1/checkpoints.csv: not a golden file"),
        "{err}"
    );
}

fn read(p: &Path) -> String {
    std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

fn col(csv: &str, name: &str) -> Vec<f64> {
    let mut l = csv.lines();
    let h: Vec<&str> = l.next().unwrap().split(',').collect();
    let i = h.iter().position(|x| *x == name).unwrap();
    l.map(|r| r.split(',').nth(i).unwrap().parse().unwrap())
        .collect()
}

/// Every file of a run tree except the wall-clock ones and the lock (it holds the writer's
/// pid), as (relative path, bytes).
fn tree(root: &Path) -> Vec<(PathBuf, Vec<u8>)> {
    let mut out = Vec::new();
    let mut stack = vec![root.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            let name = p.file_name().unwrap().to_string_lossy().to_string();
            if p.is_dir() {
                if name != "figures" {
                    stack.push(p);
                }
            } else if ![
                "timing.csv",
                "wallclock_s.txt",
                "report.md",
                "index.html",
                ".lock",
            ]
            .contains(&name.as_str())
            {
                out.push((
                    p.strip_prefix(root).unwrap().to_path_buf(),
                    std::fs::read(&p).unwrap(),
                ));
            }
        }
    }
    out.sort();
    out
}

#[test]
fn reproduce_writes_a_report_matching_its_csvs_and_resumes_to_the_same_bytes() {
    let d = tempfile::tempdir().unwrap();
    let full = d.path().join("full");
    let o = bin()
        .args(["reproduce", "--profile", "ci", "--jobs", "2", "--out"])
        .arg(&full)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let md = read(&full.join("report.md"));
    let html = read(&full.join("index.html"));
    assert!(html.starts_with("<!DOCTYPE html>") && html.contains("<table>"));
    // Table II's average-reward row: mean over the two ci seeds of each checkpoint.
    let seeds = [20250822u64, 7340113];
    let r: Vec<Vec<f64>> = seeds
        .iter()
        .map(|s| {
            col(
                &read(&full.join(format!("ci-ppo/seed-{s}/checkpoints.csv"))),
                "avg_reward",
            )
        })
        .collect();
    let row = md
        .lines()
        .skip_while(|l| !l.starts_with("## Table II"))
        .find(|l| l.starts_with("| Average reward"))
        .unwrap();
    let cells: Vec<&str> = row
        .split('|')
        .map(str::trim)
        .filter(|c| !c.is_empty())
        .collect();
    assert_eq!(cells.len() - 1, r[0].len(), "{row}");
    for (k, cell) in cells[1..].iter().enumerate() {
        let m = (r[0][k] + r[1][k]) / 2.0;
        let shown = if m.abs() >= 1000.0 {
            format!("{:.1}k", m / 1000.0)
        } else {
            format!("{m:.0}")
        };
        assert!(
            cell.starts_with(&format!("{shown} ± ")),
            "checkpoint {k}: {cell} vs mean {m}"
        );
    }
    // The scripted row: mean finish rate over seeds.
    let f: Vec<f64> = seeds
        .iter()
        .map(|s| {
            col(
                &read(&full.join(format!("ci-scripted/seed-{s}/eval.csv"))),
                "finish_rate",
            )[0]
        })
        .collect();
    let row = md
        .lines()
        .skip_while(|l| !l.starts_with("## Reference"))
        .find(|l| l.starts_with("| Course finish rate"))
        .unwrap();
    assert!(
        row.contains(&format!("{:.0}%", 100.0 * (f[0] + f[1]) / 2.0)),
        "{row}"
    );
    assert!(md.contains("## The paper's claims"));
    for fig in [
        "curve-avg_reward.svg",
        "curve-avg_waypoints_passed.svg",
        "curve-avg_collisions.svg",
        "best-ppo.svg",
        "best-sac.svg",
    ] {
        let s = read(&full.join("figures").join(fig));
        assert!(
            s.starts_with("<svg") && s.trim_end().ends_with("</svg>"),
            "{fig}"
        );
    }

    // Interrupted: kill the run part-way, then run again; same bytes as the full run.
    let part = d.path().join("part");
    let mut child = bin()
        .args(["reproduce", "--profile", "ci", "--out"])
        .arg(&part)
        .spawn()
        .unwrap();
    // Kill it once a run has written its first rows and before the report: mid-run.
    let started = |dir: &Path| {
        std::fs::read_dir(dir)
            .into_iter()
            .flatten()
            .flatten()
            .any(|spec| {
                std::fs::read_dir(spec.path())
                    .into_iter()
                    .flatten()
                    .flatten()
                    .any(|run| {
                        std::fs::read_to_string(run.path().join("train.csv"))
                            .is_ok_and(|t| t.lines().count() >= 2)
                    })
            })
    };
    let t0 = std::time::Instant::now();
    while !started(&part) {
        assert!(t0.elapsed().as_secs() < 120, "no run started in 120 s");
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    let _ = child.kill();
    let _ = child.wait();
    assert!(
        !part.join("report.md").exists(),
        "the kill landed after the report: not mid-run"
    );
    let o = bin()
        .args(["reproduce", "--profile", "ci", "--out"])
        .arg(&part)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let (a, b) = (tree(&full), tree(&part));
    assert_eq!(
        a.iter().map(|x| &x.0).collect::<Vec<_>>(),
        b.iter().map(|x| &x.0).collect::<Vec<_>>()
    );
    for ((p, x), (_, y)) in a.iter().zip(&b) {
        assert!(
            x == y,
            "{} differs after an interrupted reproduce",
            p.display()
        );
    }
    // `bless --from` takes the goldens from the complete runs: the committed ci goldens.
    let g = d.path().join("golden");
    let o = bin()
        .args(["bless", "--profile", "ci", "--from"])
        .arg(&full)
        .arg("--golden")
        .arg(&g)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let committed = tree(
        Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("golden")
            .as_path(),
    );
    let blessed = tree(&g);
    let ci: Vec<_> = committed
        .iter()
        .filter(|(p, _)| p.to_string_lossy().starts_with("ci-"))
        .collect();
    assert_eq!(ci.len(), blessed.len());
    for ((p, x), (q, y)) in ci.iter().zip(&blessed) {
        assert!(
            p == q && x == y,
            "{} differs from bless --from",
            p.display()
        );
    }
    // An incomplete run is refused, and nothing is written.
    std::fs::remove_file(full.join("ci-ppo/seed-7340113/done")).unwrap();
    let g2 = d.path().join("golden2");
    let o = bin()
        .args(["bless", "--profile", "ci", "--from"])
        .arg(&full)
        .arg("--golden")
        .arg(&g2)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("not complete"));
    assert!(!g2.exists());
    // With `--seeds` naming the seed whose runs are complete, only that seed is blessed.
    let one = d.path().join("one-seed.txt");
    std::fs::write(&one, "20250822\n").unwrap();
    let o = bin()
        .args(["bless", "--profile", "ci", "--from"])
        .arg(&full)
        .arg("--golden")
        .arg(&g2)
        .arg("--seeds")
        .arg(&one)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let blessed = tree(&g2);
    assert_eq!(blessed.len(), ci.len() / 2);
    assert!(blessed
        .iter()
        .all(|(p, _)| p.to_string_lossy().contains("seed-20250822")));
}

/// `reports/quick/report.md` is the report of the committed goldens: Tables II and III, the
/// ablation and the claims, rebuilt from `golden/quick-*` alone, and the SAC variants section
/// from `golden/sacv-*`, appear in it verbatim.
#[test]
fn the_committed_quick_report_is_the_report_of_the_committed_goldens() {
    use ductbench::experiment::profile::{load, Role};
    use ductbench::experiment::report::{
        budget, learner_data, learner_table, load_paper_tables, to_markdown,
    };
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let prof = load(root, "quick", None, &[]).unwrap();
    let golden = root.join("golden");
    let spec = |role| prof.of(role)[0];
    let data = |role| learner_data(&golden, spec(role), &prof.seeds).unwrap();
    let (ppo, sac, abl) = (data(Role::Ppo), data(Role::Sac), data(Role::SacAblation));
    let paper = load_paper_tables(root).unwrap();
    let total = spec(Role::Ppo).duct.segments;
    let report = std::fs::read_to_string(root.join("reports/quick/report.md")).unwrap();
    let mut blocks = vec![
        learner_table(&ppo, Some(&paper.ppo), total, "updates"),
        learner_table(&sac, Some(&paper.sac), total, "timesteps"),
        learner_table(&abl, None, total, "timesteps"),
    ];
    blocks.extend(ductbench::experiment::claims::section(
        &ppo,
        &sac,
        &budget(spec(Role::Ppo)),
        &budget(spec(Role::Sac)),
    ));
    // The SAC variants section, from the committed `golden/sacv-*` (paper-size runs).
    let variants = ductbench::experiment::sac_variants::blocks(root, &golden, &prof).unwrap();
    assert_eq!(variants.len(), 4, "golden/sacv-* goldens are missing");
    blocks.extend(variants);
    for b in &blocks {
        let md = to_markdown(std::slice::from_ref(b));
        assert!(
            report.contains(md.trim()),
            "reports/quick/report.md lacks, rebuilt from golden/:\n{md}\n(regenerate it: \
             ductbench reproduce --profile quick --jobs 2 --out reports/quick)"
        );
    }
}
