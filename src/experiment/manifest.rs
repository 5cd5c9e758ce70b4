//! A profile as a list of independent tasks, one (spec, seed) run folder each: the unit of a
//! cluster job array (`ductbench plan`, `run --manifest`, `slurm`).
//!
//! `manifest.tsv` is plain text, the same bytes for the same profile, seeds, overrides and
//! crate version (no time, host or absolute path in it). Lines starting with `#` carry the
//! profile name, the seeds and each `--set` override in order; then a header and one tab-separated
//! row per task: `index`, `spec`, `seed`, `run` (the run folder, relative to the manifest's
//! folder), `spec_hash`, `spec_file` (relative to the project root the task runs in). Task `i`
//! is row `i`, in the profile's order (specs, then seeds), each run folder once.

use crate::base::error::{Error, Result};
use crate::experiment::profile::{run_dir, Profile};
use std::path::{Path, PathBuf};

/// The file name of a manifest inside its folder.
pub const FILE: &str = "manifest.tsv";
const HEADER: &str = "index\tspec\tseed\trun\tspec_hash\tspec_file";

/// One task: a (spec, seed) run.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Task {
    /// The spec's name.
    pub spec: String,
    /// The master seed.
    pub seed: u64,
    /// The run folder, relative to the manifest's folder.
    pub run: PathBuf,
    /// The spec's content hash after the overrides (the run folder's identity).
    pub spec_hash: String,
    /// The spec file, relative to the project root.
    pub spec_file: PathBuf,
}

/// A profile's tasks with what is needed to rebuild its specs.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Manifest {
    /// The profile's name.
    pub profile: String,
    /// The master seeds, in the profile's order.
    pub seeds: Vec<u64>,
    /// The `--set` overrides applied to every spec, in order.
    pub sets: Vec<String>,
    /// The tasks; task `i` is `tasks[i]`.
    pub tasks: Vec<Task>,
}

impl Manifest {
    /// The tasks of `profile` (loaded with `sets`), each run folder once.
    pub fn of(profile: &Profile, sets: &[String]) -> Manifest {
        let mut tasks: Vec<Task> = Vec::new();
        for (_, spec) in &profile.specs {
            for &seed in &profile.seeds {
                let run = run_dir(Path::new(""), spec, seed);
                if tasks.iter().any(|t| t.run == run) {
                    continue;
                }
                tasks.push(Task {
                    spec: spec.name.clone(),
                    seed,
                    run,
                    spec_hash: spec.hash(),
                    spec_file: PathBuf::from("bench-spec").join(format!("{}.toml", spec.name)),
                });
            }
        }
        Manifest {
            profile: profile.name.clone(),
            seeds: profile.seeds.clone(),
            sets: sets.to_vec(),
            tasks,
        }
    }

    /// The manifest as `manifest.tsv` text.
    pub fn to_text(&self) -> String {
        let mut s = format!(
            "# ductbench task manifest: `ductbench run --manifest <this file> --index N` runs task N\n\
             # crate\tductbench {}\n# profile\t{}\n# seeds\t{}\n",
            crate::base::io::CRATE_VERSION,
            self.profile,
            self.seeds
                .iter()
                .map(|s| s.to_string())
                .collect::<Vec<_>>()
                .join(" ")
        );
        for set in &self.sets {
            s.push_str(&format!("# set\t{set}\n"));
        }
        s.push_str(HEADER);
        s.push('\n');
        for (i, t) in self.tasks.iter().enumerate() {
            s.push_str(&format!(
                "{i}\t{}\t{}\t{}\t{}\t{}\n",
                t.spec,
                t.seed,
                t.run.display(),
                t.spec_hash,
                t.spec_file.display()
            ));
        }
        s
    }

    /// Parses `manifest.tsv` text; `path` names the file in errors.
    pub fn parse(path: &Path, text: &str) -> Result<Manifest> {
        let bad = |line: usize, message: String| Error::Parse {
            path: path.to_path_buf(),
            message: format!("line {line}: {message}"),
        };
        let (mut profile, mut seeds, mut sets, mut tasks) = (None, None, Vec::new(), Vec::new());
        let mut header = false;
        for (n, line) in text.lines().enumerate() {
            let n = n + 1;
            if let Some(meta) = line.strip_prefix("# ") {
                match meta.split_once('\t') {
                    Some(("profile", v)) => profile = Some(v.to_string()),
                    Some(("seeds", v)) => {
                        let s: std::result::Result<Vec<u64>, _> =
                            v.split(' ').map(str::parse).collect();
                        seeds = Some(s.map_err(|e| bad(n, format!("seeds: {e}")))?);
                    }
                    Some(("set", v)) => sets.push(v.to_string()),
                    _ => {}
                }
                continue;
            }
            if !header {
                if line != HEADER {
                    return Err(bad(n, format!("expected the header `{HEADER}`")));
                }
                header = true;
                continue;
            }
            let f: Vec<&str> = line.split('\t').collect();
            if f.len() != 6 {
                return Err(bad(n, format!("{} fields, expected 6", f.len())));
            }
            if f[0] != tasks.len().to_string() {
                return Err(bad(
                    n,
                    format!("index {}, expected {} (rows in order)", f[0], tasks.len()),
                ));
            }
            let run = PathBuf::from(f[3]);
            if run.is_absolute() || run.components().any(|c| c.as_os_str() == "..") {
                return Err(bad(
                    n,
                    format!("run folder {}: must lie inside the manifest's folder", f[3]),
                ));
            }
            tasks.push(Task {
                spec: f[1].to_string(),
                seed: f[2]
                    .parse()
                    .map_err(|e| bad(n, format!("seed {}: {e}", f[2])))?,
                run,
                spec_hash: f[4].to_string(),
                spec_file: PathBuf::from(f[5]),
            });
        }
        let missing = |what: &str| bad(0, format!("no `# {what}` line"));
        if !header {
            return Err(bad(0, format!("no header `{HEADER}`")));
        }
        Ok(Manifest {
            profile: profile.ok_or_else(|| missing("profile"))?,
            seeds: seeds.ok_or_else(|| missing("seeds"))?,
            sets,
            tasks,
        })
    }

    /// Reads a manifest file.
    pub fn read(path: &Path) -> Result<Manifest> {
        Manifest::parse(path, &crate::base::io::read_to_string(path)?)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn text_round_trips_and_rejects_damage() {
        let m = Manifest {
            profile: "ci".into(),
            seeds: vec![3, 1],
            sets: vec!["env.episode_steps=100".into(), "eval.episodes=1".into()],
            tasks: vec![
                Task {
                    spec: "a".into(),
                    seed: 3,
                    run: "a/seed-3".into(),
                    spec_hash: "00ff".into(),
                    spec_file: "bench-spec/a.toml".into(),
                },
                Task {
                    spec: "a".into(),
                    seed: 1,
                    run: "a/seed-1".into(),
                    spec_hash: "00ff".into(),
                    spec_file: "bench-spec/a.toml".into(),
                },
            ],
        };
        let text = m.to_text();
        assert!(text.contains("\n# set\tenv.episode_steps=100\n# set\teval.episodes=1\n"));
        assert!(text.ends_with("1\ta\t1\ta/seed-1\t00ff\tbench-spec/a.toml\n"));
        let p = Path::new("m.tsv");
        assert_eq!(Manifest::parse(p, &text).unwrap(), m);
        let swapped = text.replace("\n1\ta\t1", "\n2\ta\t1");
        let e = Manifest::parse(p, &swapped).unwrap_err().to_string();
        assert!(e.contains("index 2, expected 1"), "{e}");
        let escape = text.replace("a/seed-1", "../seed-1");
        let e = Manifest::parse(p, &escape).unwrap_err().to_string();
        assert!(e.contains("inside the manifest's folder"), "{e}");
        let short = text.replace("\tbench-spec/a.toml\n", "\n");
        assert!(Manifest::parse(p, &short).is_err());
    }
}
