//! `ductbench plan`, `run`, `slurm`, `report`: a profile as independent tasks (one run folder
//! each, [`crate::experiment::manifest`]), run one at a time by a scheduler, and the report built from
//! whatever runs are complete.
//!
//! A task resumes its folder when one is there, so a requeued or preempted Slurm task (SIGTERM:
//! the learner saves at the next update, [`crate::base::stop`]) continues with the same bytes as an
//! uninterrupted run.

use crate::base::error::{Error, Result};
use crate::experiment::manifest::{Manifest, Task, FILE};
use crate::experiment::profile::{load, Profile};
use crate::experiment::spec::Spec;
use std::path::{Path, PathBuf};

/// The profile a plan is made of: its name, seeds and overrides (`plan`, `slurm`).
#[derive(Debug, clap::Args)]
pub struct ProfileArgs {
    /// Profile from bench-spec/profiles.toml (`ci`, `quick`, `paper`, `mdp-sweep`, ...).
    #[arg(long)]
    pub profile: String,
    /// Seed file overriding the profile's (one u64 per line).
    #[arg(long)]
    pub seeds: Option<PathBuf>,
    /// Override a spec field of every spec, `section.field=value` (repeatable), as for
    /// `reproduce`; the manifest records the overrides and the resulting spec hashes.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
}

/// Arguments of `ductbench plan`.
#[derive(Debug, clap::Args)]
pub struct PlanArgs {
    /// The profile.
    #[command(flatten)]
    pub of: ProfileArgs,
    /// Folder of the manifest (`<out>/manifest.tsv`) and of the tasks' run folders.
    #[arg(long)]
    pub out: PathBuf,
}

/// Arguments of `ductbench run`.
#[derive(Debug, clap::Args)]
pub struct RunArgs {
    /// The manifest written by `plan` or `slurm`.
    #[arg(long)]
    pub manifest: PathBuf,
    /// The task (row) to run, from 0; default `$SLURM_ARRAY_TASK_ID`.
    #[arg(long)]
    pub index: Option<usize>,
    /// Threads (results do not depend on it); default `$SLURM_CPUS_PER_TASK`, else 1.
    #[arg(long)]
    pub threads: Option<usize>,
}

/// Arguments of `ductbench slurm`.
#[derive(Debug, clap::Args)]
pub struct SlurmArgs {
    /// The profile.
    #[command(flatten)]
    pub of: ProfileArgs,
    /// Folder of the manifest, the sbatch scripts, the logs and the run folders.
    #[arg(long)]
    pub out: PathBuf,
    /// Slurm partition (default: the cluster's default partition).
    #[arg(long)]
    pub partition: Option<String>,
    /// Time limit per task, `[D-]HH:MM:SS` (default: the partition's). A task that reaches it
    /// is sent SIGTERM 120 s before, saves its state, and continues when resubmitted.
    #[arg(long)]
    pub time: Option<String>,
    /// CPUs per task; the task runs that many threads.
    #[arg(long, default_value_t = 2)]
    pub cpus_per_task: usize,
    /// Tasks running at once (`--array=0-(N-1)%K`; default: no limit).
    #[arg(long)]
    pub max_parallel: Option<usize>,
    /// Submit with `sbatch`: the array, then the report job after it (`afterok`).
    #[arg(long)]
    pub submit: bool,
}

/// Arguments of `ductbench report`.
#[derive(Debug, clap::Args)]
pub struct ReportArgs {
    /// Folder of the runs (a `plan`/`slurm` folder with manifest.tsv, or a `reproduce --out`
    /// folder); report.md, index.html and figures/ are written there.
    #[arg(long)]
    pub out: PathBuf,
    /// Profile, where the folder has no manifest.
    #[arg(long)]
    pub profile: Option<String>,
    /// Seed file overriding the profile's (without a manifest).
    #[arg(long)]
    pub seeds: Option<PathBuf>,
    /// Overrides (without a manifest), as for `reproduce`.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
}

/// Writes `<out>/manifest.tsv` for the profile (the same file again is a no-op; a different
/// one is refused). Returns the manifest.
pub fn plan(
    root: &Path,
    profile: &str,
    seeds: Option<&Path>,
    sets: &[String],
    out: &Path,
) -> Result<Manifest> {
    let p = load(root, profile, seeds, sets)?;
    let m = Manifest::of(&p, sets);
    for t in &m.tasks {
        // The task rebuilds its spec from this file: it must give the profile's spec.
        let s = Spec::load_with(&root.join(&t.spec_file), sets)?;
        if s.hash() != t.spec_hash {
            return Err(Error::Invalid {
                path: root.join(&t.spec_file),
                field: "name".into(),
                value: t.spec.clone(),
                allowed: "the spec named so in the profile (file name = spec name)".into(),
            });
        }
    }
    let path = out.join(FILE);
    let text = m.to_text();
    if let Ok(old) = std::fs::read_to_string(&path) {
        if old != text {
            return Err(Error::Usage(format!(
                "{} holds another plan (profile, seeds, overrides or crate version differ): \
                 choose another --out, or remove it if its runs are not needed",
                path.display()
            )));
        }
        return Ok(m);
    }
    std::fs::create_dir_all(out).map_err(|source| Error::Write {
        path: out.to_path_buf(),
        source,
    })?;
    crate::base::io::write_atomic(&path, text.as_bytes())?;
    Ok(m)
}

/// Runs `ductbench plan`.
pub fn run_plan(a: PlanArgs) -> Result<()> {
    let m = plan(
        Path::new("."),
        &a.of.profile,
        a.of.seeds.as_deref(),
        &a.of.set,
        &a.out,
    )?;
    println!(
        "{}: {} tasks (profile {}); run one with `ductbench run --manifest {} --index N`",
        a.out.join(FILE).display(),
        m.tasks.len(),
        m.profile,
        a.out.join(FILE).display()
    );
    Ok(())
}

fn env_usize(name: &str) -> Result<Option<usize>> {
    match std::env::var(name) {
        Ok(v) => {
            v.trim().parse().map(Some).map_err(|_| {
                Error::Usage(format!("${name} = {v:?}: expected a non-negative integer"))
            })
        }
        Err(_) => Ok(None),
    }
}

/// Runs (or resumes, or skips when complete) task `index` of the manifest at `path`; returns
/// the task and whether it ran.
pub fn run_task(path: &Path, index: usize, threads: usize) -> Result<(Task, bool)> {
    let m = Manifest::read(path)?;
    let t = m.tasks.get(index).cloned().ok_or_else(|| Error::Invalid {
        path: path.to_path_buf(),
        field: "--index".into(),
        value: index.to_string(),
        allowed: format!(
            "0..={} (the manifest's tasks)",
            m.tasks.len().saturating_sub(1)
        ),
    })?;
    let spec = Spec::load_with(&t.spec_file, &m.sets)?;
    if spec.hash() != t.spec_hash {
        return Err(Error::Usage(format!(
            "{}: task {index} was planned with spec hash {}, but {} now gives {}: the spec \
             changed since `plan` (run from the project root the plan was made in, or plan again \
             into a new folder)",
            path.display(),
            t.spec_hash,
            t.spec_file.display(),
            spec.hash()
        )));
    }
    let dir = path.parent().unwrap_or(Path::new(".")).join(&t.run);
    crate::learn::runfolder::admit(
        &dir,
        &crate::experiment::runs::run_identity(&spec, t.seed),
        false,
    )?;
    if crate::experiment::runs::run_complete(&spec, &dir) {
        return Ok((t, false));
    }
    if let Some(k) = crate::learn::runfolder::checkpoints_in(&dir).last() {
        eprintln!(
            "resuming {} from its saved state at update {k}",
            dir.display()
        );
    }
    crate::experiment::runs::run_one(&spec, t.seed, &dir, threads, false)?;
    Ok((t, true))
}

/// Runs `ductbench run`.
pub fn run_run(a: RunArgs) -> Result<()> {
    let index = match a.index {
        Some(i) => i,
        None => env_usize("SLURM_ARRAY_TASK_ID")?.ok_or_else(|| {
            Error::Usage("no task: give --index N (or run as a Slurm array task)".into())
        })?,
    };
    let threads = match a.threads {
        Some(t) => t,
        None => env_usize("SLURM_CPUS_PER_TASK")?.unwrap_or(1),
    };
    if threads == 0 || threads > 256 {
        return Err(Error::Usage(format!(
            "--threads {threads}: allowed 1..=256"
        )));
    }
    let t0 = std::time::Instant::now();
    eprintln!(
        "task {index} of {}: {threads} thread{}",
        a.manifest.display(),
        if threads == 1 { "" } else { "s" }
    );
    let (t, ran) = run_task(&a.manifest, index, threads)?;
    eprintln!(
        "task {index}: {} seed {} {} ({:.1} s)",
        t.spec,
        t.seed,
        if ran {
            "done"
        } else {
            "already complete, skipped"
        },
        t0.elapsed().as_secs_f64()
    );
    Ok(())
}

/// Checks a Slurm time limit: `[D-]HH:MM:SS` (or `MM:SS`, `HH:MM:SS`), digits only.
fn check_time(t: &str) -> bool {
    let (days, rest) = match t.split_once('-') {
        Some((d, r)) => (Some(d), r),
        None => (None, t),
    };
    let parts: Vec<&str> = rest.split(':').collect();
    let digits = |s: &str| !s.is_empty() && s.len() <= 3 && s.bytes().all(|b| b.is_ascii_digit());
    days.is_none_or(digits) && (2..=3).contains(&parts.len()) && parts.iter().all(|p| digits(p))
}

/// The sbatch scripts of a planned folder: (array script, report script).
pub fn sbatch_scripts(
    m: &Manifest,
    out: &Path,
    root: &Path,
    exe: &Path,
    a: &SlurmArgs,
) -> (String, String) {
    let q = |p: &Path| shell_quote(&p.display().to_string());
    let n = m.tasks.len();
    let mut head = format!(
        "#!/bin/bash\n# Written by `ductbench slurm --profile {}`: one task per manifest row.\n",
        m.profile
    );
    head.push_str(&format!("#SBATCH --chdir={}\n", root.display()));
    if let Some(p) = &a.partition {
        head.push_str(&format!("#SBATCH --partition={p}\n"));
    }
    let mut array = head.clone();
    array.push_str(&format!("#SBATCH --job-name=ductbench-{}\n", m.profile));
    array.push_str(&format!(
        "#SBATCH --array=0-{}{}\n",
        n.saturating_sub(1),
        a.max_parallel.map(|k| format!("%{k}")).unwrap_or_default()
    ));
    array.push_str(&format!("#SBATCH --cpus-per-task={}\n", a.cpus_per_task));
    if let Some(t) = &a.time {
        array.push_str(&format!("#SBATCH --time={t}\n"));
    }
    array.push_str(&format!(
        "#SBATCH --requeue\n#SBATCH --signal=B:TERM@120\n#SBATCH --open-mode=append\n\
         #SBATCH --output={}/logs/task-%A_%a.out\n\
         # A requeued or resubmitted task resumes its run folder with the same bytes.\n\
         exec {} run --manifest {} --threads \"${{SLURM_CPUS_PER_TASK:-1}}\"\n",
        out.display(),
        q(exe),
        q(&out.join(FILE))
    ));
    let mut report = head;
    report.push_str(&format!(
        "#SBATCH --job-name=ductbench-{}-report\n#SBATCH --cpus-per-task=1\n\
         #SBATCH --output={}/logs/report-%j.out\n\
         # Submitted with --dependency=afterok:<array job>: runs once every task succeeded.\n\
         exec {} report --out {}\n",
        m.profile,
        out.display(),
        q(exe),
        q(out)
    ));
    (array, report)
}

fn shell_quote(s: &str) -> String {
    if s.bytes()
        .all(|b| b.is_ascii_alphanumeric() || b"/._-+=:,".contains(&b))
    {
        s.to_string()
    } else {
        format!("'{}'", s.replace('\'', "'\\''"))
    }
}

fn absolute(p: &Path) -> Result<PathBuf> {
    std::fs::canonicalize(p).map_err(|source| Error::Read {
        path: p.to_path_buf(),
        source,
    })
}

fn sbatch(args: &[&str]) -> Result<String> {
    let o = std::process::Command::new("sbatch")
        .arg("--parsable")
        .args(args)
        .output()
        .map_err(|e| {
            Error::Usage(format!(
                "--submit: cannot run sbatch ({e}); is Slurm's client installed and on PATH?"
            ))
        })?;
    if !o.status.success() {
        return Err(Error::CheckFailed(format!(
            "sbatch {} failed ({}): {}",
            args.join(" "),
            o.status,
            String::from_utf8_lossy(&o.stderr).trim()
        )));
    }
    let text = String::from_utf8_lossy(&o.stdout);
    // `--parsable` prints `jobid` or `jobid;cluster`.
    Ok(text.trim().split(';').next().unwrap_or("").to_string())
}

/// Runs `ductbench slurm`.
pub fn run_slurm(a: SlurmArgs) -> Result<()> {
    let cl = |field: &str, value: String, allowed: &str| Error::Invalid {
        path: PathBuf::from("<command line>"),
        field: field.into(),
        value,
        allowed: allowed.into(),
    };
    if a.cpus_per_task == 0 || a.cpus_per_task > 256 {
        return Err(cl(
            "--cpus-per-task",
            a.cpus_per_task.to_string(),
            "1..=256",
        ));
    }
    if a.max_parallel == Some(0) {
        return Err(cl("--max-parallel", "0".into(), "at least 1"));
    }
    if let Some(t) = &a.time {
        if !check_time(t) {
            return Err(cl(
                "--time",
                t.clone(),
                "[D-]HH:MM:SS, e.g. 12:00:00 or 1-00:00:00",
            ));
        }
    }
    if let Some(p) = &a.partition {
        if p.is_empty()
            || !p
                .bytes()
                .all(|b| b.is_ascii_alphanumeric() || b"_-.".contains(&b))
        {
            return Err(cl(
                "--partition",
                p.clone(),
                "a partition name (letters, digits, _ - .)",
            ));
        }
    }
    let m = plan(
        Path::new("."),
        &a.of.profile,
        a.of.seeds.as_deref(),
        &a.of.set,
        &a.out,
    )?;
    let out = absolute(&a.out)?;
    let root = absolute(Path::new("."))?;
    let exe = std::env::current_exe().map_err(|source| Error::Read {
        path: PathBuf::from("<current executable>"),
        source,
    })?;
    let (array, report) = sbatch_scripts(&m, &out, &root, &exe, &a);
    std::fs::create_dir_all(out.join("logs")).map_err(|source| Error::Write {
        path: out.join("logs"),
        source,
    })?;
    let (pa, pr) = (out.join("array.sbatch"), out.join("report.sbatch"));
    crate::base::io::write_atomic(&pa, array.as_bytes())?;
    crate::base::io::write_atomic(&pr, report.as_bytes())?;
    println!(
        "{}: {} tasks; {} and {}",
        out.join(FILE).display(),
        m.tasks.len(),
        pa.display(),
        pr.display()
    );
    if a.submit {
        let array_id = sbatch(&[&pa.display().to_string()])?;
        let dep = format!("--dependency=afterok:{array_id}");
        let report_id = sbatch(&[&dep, "--kill-on-invalid-dep=yes", &pr.display().to_string()])?;
        println!("array job {array_id} ({} tasks)", m.tasks.len());
        println!("report job {report_id} (after every task succeeded)");
    } else {
        println!(
            "submit: sbatch --parsable {}  then  sbatch --dependency=afterok:<array job> {}",
            pa.display(),
            pr.display()
        );
    }
    Ok(())
}

/// The profile of a run folder: from its manifest, else from the arguments.
fn report_profile(a: &ReportArgs) -> Result<Profile> {
    let mpath = a.out.join(FILE);
    if mpath.is_file() {
        if a.profile.is_some() || a.seeds.is_some() || !a.set.is_empty() {
            return Err(Error::Usage(format!(
                "{} names the profile, seeds and overrides: drop --profile, --seeds and --set",
                mpath.display()
            )));
        }
        let m = Manifest::read(&mpath)?;
        let mut p = load(Path::new("."), &m.profile, None, &m.sets)?;
        p.seeds = m.seeds.clone();
        return Ok(p);
    }
    let name = a.profile.as_deref().ok_or_else(|| {
        Error::Usage(format!(
            "{} has no {FILE}: give --profile (and the --seeds/--set the runs were made with)",
            a.out.display()
        ))
    })?;
    load(Path::new("."), name, a.seeds.as_deref(), &a.set)
}

/// Runs `ductbench report`: the report over the seeds whose every run is complete; the
/// missing runs are printed and listed in the report's provenance.
pub fn run_report(a: ReportArgs) -> Result<()> {
    let mut p = report_profile(&a)?;
    let mut missing = Vec::new();
    let mut complete_seeds = Vec::new();
    let mut prov = Vec::new();
    for &seed in &p.seeds {
        let mut all = true;
        for (_, spec) in &p.specs {
            let dir = crate::experiment::profile::run_dir(&a.out, spec, seed);
            let done = matches!(
                crate::experiment::runs::recorded_complete(spec, seed, &dir),
                Ok(true)
            );
            if done {
                prov.push((
                    format!("run {} seed {seed}", spec.name),
                    crate::experiment::runs::run_seconds_cell(&dir),
                ));
            } else {
                all = false;
                missing.push(dir.display().to_string());
            }
        }
        if all {
            complete_seeds.push(seed);
        }
    }
    for m in &missing {
        eprintln!("missing (not complete): {m}");
    }
    if complete_seeds.is_empty() {
        return Err(Error::CheckFailed(format!(
            "report --out {}: no seed has every run of profile {} complete ({} runs missing)",
            a.out.display(),
            p.name,
            missing.len()
        )));
    }
    p.seeds = complete_seeds;
    let mut provenance = super::reproduce::provenance(&p, "report (from the runs on disk)");
    provenance.extend(prov);
    if !missing.is_empty() {
        provenance.push((
            "missing runs (not in this report)".into(),
            missing.join(", "),
        ));
    }
    let written =
        crate::experiment::report::write_report(&crate::experiment::report::ReportInputs {
            root: Path::new("."),
            out: &a.out,
            profile: &p,
            provenance,
        })?;
    eprintln!(
        "report: {} ({} files; seeds {}; {} runs missing)",
        a.out.join("report.md").display(),
        written.len(),
        p.seeds
            .iter()
            .map(|s| s.to_string())
            .collect::<Vec<_>>()
            .join(", "),
        missing.len()
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn time_limits() {
        for ok in ["12:00:00", "0:30", "1-00:00:00", "100:00:00"] {
            assert!(check_time(ok), "{ok}");
        }
        for bad in ["", "12", "1h", "12:00:00:00", "a-01:00:00", "1-", "12::00"] {
            assert!(!check_time(bad), "{bad}");
        }
    }

    #[test]
    fn quoting() {
        assert_eq!(shell_quote("/a/b-c.d"), "/a/b-c.d");
        assert_eq!(shell_quote("/a b/it's"), "'/a b/it'\\''s'");
    }
}
