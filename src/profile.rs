//! Reproduction profiles (`bench-spec/profiles.toml`) and seed sets (`seeds/*.txt`).

use crate::error::{Error, Result};
use crate::spec::Spec;
use serde::Deserialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// One profile's entry in `profiles.toml`.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ProfileEntry {
    /// Seed file, relative to the project root.
    pub seeds: PathBuf,
    /// PPO spec name (Table II).
    pub ppo: String,
    /// SAC spec name with the paper's settings (Table III).
    pub sac: String,
    /// SAC ablation spec name (learning rate 3e-4).
    pub sac_ablation: String,
    /// Scripted-pilot spec name (reference row).
    pub scripted: String,
}

/// What a spec contributes to the report.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum Role {
    /// Table II.
    Ppo,
    /// Table III.
    Sac,
    /// The SAC 3e-4 ablation.
    SacAblation,
    /// The scripted pilot's reference row.
    Scripted,
}

impl Role {
    /// Human-readable label.
    pub fn label(self) -> &'static str {
        match self {
            Role::Ppo => "PPO",
            Role::Sac => "SAC (paper settings, lr 3e-2)",
            Role::SacAblation => "SAC ablation (lr 3e-4)",
            Role::Scripted => "Scripted pilot",
        }
    }
}

/// A loaded profile.
#[derive(Clone, Debug)]
pub struct Profile {
    /// Profile name.
    pub name: String,
    /// Master seeds.
    pub seeds: Vec<u64>,
    /// (role, spec) in report order.
    pub specs: Vec<(Role, Spec)>,
}

/// Reads a seed file: one u64 per line; `#` starts a comment; blank lines ignored.
pub fn read_seeds(path: &Path) -> Result<Vec<u64>> {
    let text = crate::io::read_to_string(path)?;
    let mut seeds = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let l = line.split('#').next().unwrap_or("").trim();
        if l.is_empty() {
            continue;
        }
        let s = l.parse::<u64>().map_err(|_| Error::Parse {
            path: path.to_path_buf(),
            message: format!(
                "line {}: `{l}` is not a seed (allowed: an integer 0..=18446744073709551615)",
                i + 1
            ),
        })?;
        if seeds.contains(&s) {
            return Err(Error::Parse {
                path: path.to_path_buf(),
                message: format!("line {}: seed {s} repeated", i + 1),
            });
        }
        seeds.push(s);
    }
    if seeds.is_empty() {
        return Err(Error::Parse {
            path: path.to_path_buf(),
            message: "no seeds".into(),
        });
    }
    Ok(seeds)
}

/// Loads profile `name` from `<root>/bench-spec/profiles.toml`, with its specs and seeds
/// (`seeds` overrides the profile's seed file).
pub fn load(root: &Path, name: &str, seeds: Option<&Path>) -> Result<Profile> {
    let path = root.join("bench-spec/profiles.toml");
    let text = crate::io::read_to_string(&path)?;
    let all: BTreeMap<String, ProfileEntry> = toml::from_str(&text).map_err(|e| Error::Parse {
        path: path.clone(),
        message: e.to_string(),
    })?;
    let e = all.get(name).ok_or_else(|| Error::Invalid {
        path: path.clone(),
        field: "--profile".into(),
        value: name.into(),
        allowed: format!(
            "one of: {}",
            all.keys().cloned().collect::<Vec<_>>().join(", ")
        ),
    })?;
    let seeds = read_seeds(
        &seeds
            .map(Path::to_path_buf)
            .unwrap_or_else(|| root.join(&e.seeds)),
    )?;
    let mut specs = Vec::new();
    for (role, s) in [
        (Role::Ppo, &e.ppo),
        (Role::Sac, &e.sac),
        (Role::SacAblation, &e.sac_ablation),
        (Role::Scripted, &e.scripted),
    ] {
        specs.push((
            role,
            Spec::load(&root.join("bench-spec").join(format!("{s}.toml")))?,
        ));
    }
    // Run folders are named by spec name: two different specs under one name would share them.
    for (a, (ra, sa)) in specs.iter().enumerate() {
        if let Some((rb, sb)) = specs[..a]
            .iter()
            .find(|(_, sb)| sb.name == sa.name && sb.hash() != sa.hash())
        {
            return Err(Error::Invalid {
                path: path.clone(),
                field: format!("{name}.{}", ra.label()),
                value: format!("spec name \"{}\" (hash {})", sa.name, sa.hash()),
                allowed: format!(
                    "a name no other spec of the profile has: {} is also \"{}\" (hash {}), \
                     and run folders are named by spec name",
                    rb.label(),
                    sb.name,
                    sb.hash()
                ),
            });
        }
    }
    Ok(Profile {
        name: name.into(),
        seeds,
        specs,
    })
}

/// The run folder of (spec, seed) under `out`.
pub fn run_dir(out: &Path, spec: &Spec, seed: u64) -> PathBuf {
    out.join(&spec.name).join(format!("seed-{seed}"))
}

/// The CSVs of a run that are golden (byte-compared): everything but `timing.csv`.
pub fn golden_files(spec: &Spec) -> &'static [&'static str] {
    match spec.algo {
        crate::spec::Algo::Scripted => &["eval.csv"],
        _ => &["checkpoints.csv", "train.csv"],
    }
}
