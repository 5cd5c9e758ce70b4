//! `verify --checkpoint K`: one interval of each learner run re-derived from the state at the
//! checkpoint before it, on the `ci` profile (its complete runs, with their states, stand in
//! for a committed paper-scale golden folder).

use std::path::Path;
use std::process::{Command, Output};

const BIN: &str = env!("CARGO_BIN_EXE_ductbench");
/// SAC keeps only its newest state by default (its replay buffer makes states large).
const KEEP: &str = "sac.keep_states=0";

/// `verify --profile ci --checkpoint K` (with the runs' `--set`), to be completed.
fn spot(k: &str) -> Command {
    let mut c = Command::new(BIN);
    c.args([
        "verify",
        "--profile",
        "ci",
        "--set",
        KEEP,
        "--checkpoint",
        k,
    ]);
    c
}

fn verify(golden: &Path, k: &str) -> Output {
    spot(k).arg("--golden").arg(golden).output().unwrap()
}

fn text(o: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

#[test]
fn an_interval_re_derives_byte_for_byte_and_an_altered_value_is_named() {
    let d = tempfile::tempdir().unwrap();
    let runs = d.path().join("ci");
    let o = Command::new(BIN)
        .args([
            "reproduce",
            "--profile",
            "ci",
            "--set",
            KEEP,
            "--jobs",
            "2",
            "--out",
        ])
        .arg(&runs)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o));

    // PPO update 5 from the state at 4 (the SAC specs have no checkpoint 5: skipped).
    let o = verify(&runs, "5");
    assert!(o.status.success(), "{}", text(&o));
    let t = text(&o);
    assert!(t.contains("ci-ppo seed 20250822: 4..5 identical"), "{t}");
    assert!(t.contains("ci-ppo seed 7340113: 4..5 identical"), "{t}");
    assert!(t.contains("ci-sac: 5 is not one of its checkpoints"), "{t}");
    assert!(t.contains("2 runs identical"), "{t}");

    // Goldens with CSVs only (as `bless` writes them): the states are found in
    // `reports/<profile>/` under the working folder, or in the folder `--states` names.
    let w = d.path().join("work");
    let csvs = w.join("golden");
    for seed in ["20250822", "7340113"] {
        let from = runs.join(format!("ci-ppo/seed-{seed}"));
        let to = csvs.join(format!("ci-ppo/seed-{seed}"));
        std::fs::create_dir_all(&to).unwrap();
        for f in ["train.csv", "checkpoints.csv"] {
            std::fs::copy(from.join(f), to.join(f)).unwrap();
        }
    }
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    for f in ["bench-spec", "seeds"] {
        std::os::unix::fs::symlink(root.join(f), w.join(f)).unwrap();
    }
    let in_work = |extra: &[&str]| spot("5").current_dir(&w).args(extra).output().unwrap();
    let o = in_work(&["--states"]);
    assert_eq!(
        o.status.code(),
        Some(2),
        "--states needs a folder: {}",
        text(&o)
    );
    let o = in_work(&[]);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    let t = text(&o);
    assert!(
        t.contains("ci-ppo: no ckpt-4.state (the state at checkpoint 4) in golden/ci-ppo/seed-")
            && t.contains("or reports/ci/ci-ppo/seed-"),
        "{t}"
    );
    let o = in_work(&["--states", runs.to_str().unwrap()]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("2 runs identical"), "{}", text(&o));
    std::fs::create_dir_all(w.join("reports")).unwrap();
    std::os::unix::fs::symlink(&runs, w.join("reports/ci")).unwrap();
    let o = in_work(&[]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(
        text(&o).contains("ci-ppo seed 7340113: 4..5 identical"),
        "{}",
        text(&o)
    );
    // SAC timestep 100 from the state at 80, both SAC specs; and the first checkpoint (from
    // the start). A seed whose run folder is absent is named once, not checked.
    std::fs::remove_dir_all(runs.join("ci-sac-lr3e-4/seed-20250822")).unwrap();
    let o = verify(&runs, "100");
    assert!(o.status.success(), "{}", text(&o));
    let t = text(&o);
    assert!(
        t.contains("ci-sac-lr3e-4 seed 7340113: 80..100 identical"),
        "{t}"
    );
    assert!(
        t.contains("not checked: ci-sac-lr3e-4: no run folder in")
            && t.contains("for seed 20250822"),
        "{t}"
    );
    assert!(t.contains("3 runs identical"), "{t}");
    let o = verify(&runs, "1");
    assert!(o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("ci-ppo seed 20250822: 0..1 identical"));

    // A value altered in a row the interval re-derives: exit 1 naming file, row and column.
    let train = runs.join("ci-ppo/seed-20250822/train.csv");
    let csv = std::fs::read_to_string(&train).unwrap();
    let lines: Vec<&str> = csv.lines().collect();
    let mut cells: Vec<String> = lines[5].split(',').map(String::from).collect();
    assert_eq!(cells[0], "5");
    cells[2] = format!("{}1", cells[2]);
    let mut altered: Vec<String> = lines.iter().map(|l| l.to_string()).collect();
    altered[5] = cells.join(",");
    std::fs::write(&train, altered.join("\n") + "\n").unwrap();
    let o = verify(&runs, "5");
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    let t = text(&o);
    assert!(
        t.contains("ci-ppo/seed-20250822/train.csv")
            && t.contains("row 6")
            && t.contains("column `mean_return`"),
        "{t}"
    );
    std::fs::write(&train, &csv).unwrap();

    // Without the state before the interval, a run is not checked; with none, refused.
    for seed in ["20250822", "7340113"] {
        std::fs::remove_file(runs.join(format!("ci-ppo/seed-{seed}/ckpt-4.state"))).unwrap();
    }
    let o = verify(&runs, "5");
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(text(&o).contains("no run could be checked"), "{}", text(&o));
    assert!(text(&o).contains("no ckpt-4.state"), "{}", text(&o));
}
