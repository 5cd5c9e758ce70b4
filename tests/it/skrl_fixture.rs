//! Our PPO and SAC against skrl 1.4.3 itself, on the committed fixtures of
//! `tests/fixtures/skrl/` (`make.py` there ran skrl on inputs ductbench recorded).

use ductbench::base::npy::Array;
use ductbench::experiment::skrl_fixture::{compare, run, Compared, Mutation, CASES};
use std::path::PathBuf;

fn dir(case: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures/skrl")
        .join(case)
}

fn table(case: &str, rows: &[Compared]) -> String {
    let mut s = format!("{case}:\n");
    for r in rows {
        s += &format!(
            "  {:<18} n={:<7} worst/tol={:<10.3e} max|d|={:.3e}{}\n",
            r.name,
            r.n,
            r.worst,
            r.max_abs,
            if r.ok() { "" } else { "  FAIL" }
        );
    }
    s
}

/// The committed inputs are what ductbench records today, bit for bit (so skrl's outputs
/// answer the same question our learners are asked).
#[test]
fn committed_inputs_are_rederived_bit_for_bit() {
    for case in CASES {
        let (ins, _) = run(case, Mutation::None).unwrap();
        assert!(!ins.is_empty());
        for (k, a) in ins {
            let p = dir(case).join(format!("in_{k}.npy"));
            let committed = std::fs::read(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
            assert!(
                committed == a.to_bytes(),
                "{} differs from what ductbench records",
                p.display()
            );
        }
        let json = std::fs::read_to_string(dir(case).join("case.json")).unwrap();
        assert_eq!(
            json,
            ductbench::experiment::skrl_fixture::case_json(case).unwrap()
        );
    }
}

/// Every quantity skrl recorded, within the stated tolerance.
#[test]
fn learners_match_skrl_within_tolerance() {
    for case in CASES {
        let (_, ours) = run(case, Mutation::None).unwrap();
        let rows = compare(case, &ours, &dir(case)).unwrap();
        let t = table(case, &rows);
        eprintln!("{t}");
        // One row per skrl file, and every quantity we compute has its skrl file.
        assert_eq!(rows.len(), ours.len(), "{t}");
        assert!(rows.iter().all(Compared::ok), "{t}");
    }
}

/// A deliberately wrong mask or target is caught, in every case.
#[test]
fn wrong_mask_or_target_fails_the_comparison() {
    for case in CASES {
        for m in [Mutation::NoDoneMask, Mutation::Gamma098] {
            let (_, ours) = run(case, m).unwrap();
            let rows = compare(case, &ours, &dir(case)).unwrap();
            let bad: Vec<&str> = rows
                .iter()
                .filter(|r| !r.ok())
                .map(|r| r.name.as_str())
                .collect();
            assert!(
                !bad.is_empty(),
                "{case} {m:?} passed:\n{}",
                table(case, &rows)
            );
            // The targets themselves move, not only what follows from them.
            let target = if case == "ppo" {
                "u1_returns"
            } else {
                "targets"
            };
            assert!(bad.contains(&target), "{case} {m:?}: {bad:?}");
        }
    }
}

#[test]
fn a_missing_counterpart_or_nan_fails() {
    let (_, mut ours) = run("sac-variant", Mutation::None).unwrap();
    ours.retain(|(k, _)| k != "alpha");
    if let Some((_, a)) = ours.iter_mut().find(|(k, _)| k == "critic_loss") {
        *a = Array::f64(&[10], vec![f64::NAN; 10]);
    }
    let rows = compare("sac-variant", &ours, &dir("sac-variant")).unwrap();
    let bad: Vec<&str> = rows
        .iter()
        .filter(|r| !r.ok())
        .map(|r| r.name.as_str())
        .collect();
    assert_eq!(bad, ["alpha", "critic_loss"]);
}
