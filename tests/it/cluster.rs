//! `plan`, `run --manifest`, `slurm` (without submitting) and `report` from partial runs. The
//! real-cluster test (job array, requeue) is `.ci/slurm-test`.

use std::path::Path;
use std::process::{Command, Output};

const BIN: &str = env!("CARGO_BIN_EXE_ductbench");

fn ductbench(args: &[&str], dir: &Path) -> Output {
    Command::new(BIN)
        .args(args)
        .env_remove("SLURM_ARRAY_TASK_ID")
        .env_remove("SLURM_CPUS_PER_TASK")
        .arg("--out")
        .arg(dir)
        .output()
        .unwrap()
}

fn ok(o: &Output) -> String {
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn run_task(manifest: &Path, args: &[&str], env: &[(&str, &str)]) -> Output {
    let mut c = Command::new(BIN);
    c.arg("run").arg("--manifest").arg(manifest).args(args);
    c.env_remove("SLURM_ARRAY_TASK_ID")
        .env_remove("SLURM_CPUS_PER_TASK");
    for (k, v) in env {
        c.env(k, v);
    }
    c.output().unwrap()
}

#[test]
fn a_plan_is_the_same_bytes_every_time_and_another_plan_is_refused() {
    let d = tempfile::tempdir().unwrap();
    let (a, b) = (d.path().join("a"), d.path().join("b"));
    ok(&ductbench(&["plan", "--profile", "ci"], &a));
    ok(&ductbench(&["plan", "--profile", "ci"], &b));
    let text = std::fs::read_to_string(a.join("manifest.tsv")).unwrap();
    assert_eq!(
        text,
        std::fs::read_to_string(b.join("manifest.tsv")).unwrap()
    );
    // 4 specs × 2 seeds, in profile order, each with its spec's hash.
    let rows: Vec<&str> = text.lines().filter(|l| !l.starts_with('#')).collect();
    assert_eq!(rows[0], "index\tspec\tseed\trun\tspec_hash\tspec_file");
    assert_eq!(rows.len(), 9);
    let h = ductbench::experiment::spec::Spec::load(Path::new("bench-spec/ci-ppo.toml"))
        .unwrap()
        .hash();
    assert_eq!(
        rows[1],
        format!("0\tci-ppo\t20250822\tci-ppo/seed-20250822\t{h}\tbench-spec/ci-ppo.toml")
    );
    // The same plan again is a no-op; another one into the same folder is refused.
    ok(&ductbench(&["plan", "--profile", "ci"], &a));
    let o = ductbench(&["plan", "--profile", "ci", "--set", "eval.episodes=1"], &a);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("holds another plan"), "{}", stderr(&o));
    assert_eq!(
        std::fs::read_to_string(a.join("manifest.tsv")).unwrap(),
        text
    );
    let o = ductbench(&["plan", "--profile", "nope"], &d.path().join("c"));
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("--profile") && stderr(&o).contains("ci"));
    assert!(
        !d.path().join("c").exists(),
        "a refused plan writes nothing"
    );
}

#[test]
fn tasks_run_from_the_manifest_give_the_goldens_and_the_report_says_what_is_missing() {
    let d = tempfile::tempdir().unwrap();
    let out = d.path().join("ci");
    ok(&ductbench(&["plan", "--profile", "ci"], &out));
    let m = out.join("manifest.tsv");
    let text = std::fs::read_to_string(&m).unwrap();
    let rows: Vec<Vec<String>> = text
        .lines()
        .filter(|l| !l.starts_with('#'))
        .skip(1)
        .map(|l| l.split('\t').map(String::from).collect())
        .collect();
    // No task chosen: refused. Out of range: refused naming the range.
    let o = run_task(&m, &[], &[]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("--index"), "{}", stderr(&o));
    let o = run_task(&m, &["--index", "8"], &[]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("0..=7"), "{}", stderr(&o));
    let o = run_task(&m, &[], &[("SLURM_ARRAY_TASK_ID", "x")]);
    assert_eq!(o.status.code(), Some(2));
    // Every task of the first seed, one by --index and the rest as array tasks.
    let first: Vec<usize> = (0..rows.len())
        .filter(|&i| rows[i][2] == "20250822")
        .collect();
    for (n, &i) in first.iter().enumerate() {
        let o = if n == 0 {
            run_task(&m, &["--index", &i.to_string(), "--threads", "2"], &[])
        } else {
            let id = i.to_string();
            run_task(
                &m,
                &[],
                &[("SLURM_ARRAY_TASK_ID", &id), ("SLURM_CPUS_PER_TASK", "1")],
            )
        };
        assert!(o.status.success(), "task {i}: {}", stderr(&o));
    }
    // A complete task again is skipped.
    let o = run_task(&m, &["--index", &first[0].to_string()], &[]);
    assert!(
        stderr(&o).contains("already complete, skipped"),
        "{}",
        stderr(&o)
    );
    for &i in &first {
        let run = &rows[i][3];
        let gdir = Path::new("golden").join(run);
        let mut n = 0;
        for f in ["checkpoints.csv", "train.csv", "eval.csv"] {
            if gdir.join(f).is_file() {
                assert_eq!(
                    std::fs::read(gdir.join(f)).unwrap(),
                    std::fs::read(out.join(run).join(f)).unwrap(),
                    "{run}/{f}"
                );
                n += 1;
            }
        }
        assert!(n > 0, "{run}: no golden compared");
    }
    // The report covers the complete seed and names the missing runs.
    let o = Command::new(BIN)
        .args(["report", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let missing = stderr(&o).matches("missing (not complete)").count();
    assert_eq!(missing, 4, "{}", stderr(&o));
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(
        report.contains("(1 seed: 20250822)"),
        "the report is over the complete seed"
    );
    assert!(report.contains("missing runs (not in this report)"));
    assert!(report.contains("seed-7340113"));
    // A report with no complete seed is an error (exit 1) and writes nothing.
    let empty = d.path().join("empty");
    ok(&ductbench(&["plan", "--profile", "ci"], &empty));
    let o = Command::new(BIN)
        .args(["report", "--out"])
        .arg(&empty)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(!empty.join("report.md").exists());
    // A spec that changed since the plan is refused by its task.
    let edited = text.replace(&rows[0][4], "0123456789abcdef");
    std::fs::write(&m, edited).unwrap();
    let o = run_task(&m, &["--index", "0"], &[]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains("changed since `plan`"),
        "{}",
        stderr(&o)
    );
}

#[test]
fn slurm_writes_an_array_and_a_report_job_and_refuses_bad_arguments() {
    let d = tempfile::tempdir().unwrap();
    let out = d.path().join("s");
    let o = ductbench(
        &[
            "slurm",
            "--profile",
            "ci",
            "--partition",
            "gpu-a",
            "--time",
            "1-02:00:00",
            "--cpus-per-task",
            "4",
            "--max-parallel",
            "3",
        ],
        &out,
    );
    ok(&o);
    let array = std::fs::read_to_string(out.join("array.sbatch")).unwrap();
    for line in [
        "#SBATCH --array=0-7%3",
        "#SBATCH --cpus-per-task=4",
        "#SBATCH --time=1-02:00:00",
        "#SBATCH --partition=gpu-a",
        "#SBATCH --requeue",
        "--threads \"${SLURM_CPUS_PER_TASK:-1}\"",
    ] {
        assert!(array.contains(line), "{line} in\n{array}");
    }
    assert!(array.contains(" run --manifest "), "{array}");
    let report = std::fs::read_to_string(out.join("report.sbatch")).unwrap();
    assert!(report.contains(" report --out "), "{report}");
    assert!(out.join("manifest.tsv").is_file() && out.join("logs").is_dir());
    for (flag, value, says) in [
        ("--time", "12h", "[D-]HH:MM:SS"),
        ("--cpus-per-task", "0", "1..=256"),
        ("--max-parallel", "0", "at least 1"),
        ("--partition", "a b", "partition name"),
    ] {
        let bad = d.path().join(format!("bad{flag}"));
        let o = ductbench(&["slurm", "--profile", "ci", flag, value], &bad);
        assert_eq!(o.status.code(), Some(2), "{flag}");
        assert!(
            stderr(&o).contains(flag) && stderr(&o).contains(says),
            "{flag}: {}",
            stderr(&o)
        );
        assert!(!bad.exists(), "{flag}: nothing written");
    }
}
