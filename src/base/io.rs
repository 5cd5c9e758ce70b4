//! Output helpers: atomic file writes (no partial output files) and fixed float formatting.

use crate::base::error::{Error, Result};
use std::path::{Path, PathBuf};

/// Writes `bytes` to `path` atomically: to a temporary file beside it first
/// (`<name>.<pid>.<n>.tmp`, unique per process and call, so concurrent writers never share
/// one), then renamed over `path`. Creates parent dirs. On any error the temporary file is
/// removed.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    write_via_tmp(path, bytes, false)
}

/// [`write_atomic`] that also survives a power loss: the temporary file is flushed to the disk
/// (`fsync`) before the rename, and the folder after it, so the name never points at missing
/// data. For the files a resume depends on (checkpoint states and policies, `run.id`, `done`);
/// the CSVs, rewritten whole at every checkpoint and kept in the states, need not pay for it.
pub fn write_durable(path: &Path, bytes: &[u8]) -> Result<()> {
    write_via_tmp(path, bytes, true)
}

fn write_via_tmp(path: &Path, bytes: &[u8], durable: bool) -> Result<()> {
    static COUNTER: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    let werr = |source| Error::Write {
        path: path.to_path_buf(),
        source,
    };
    let parent = path.parent().filter(|p| !p.as_os_str().is_empty());
    if let Some(parent) = parent {
        std::fs::create_dir_all(parent).map_err(werr)?;
    }
    let n = COUNTER.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let mut tmp = path.as_os_str().to_owned();
    tmp.push(format!(".{}.{n}.tmp", std::process::id()));
    let write = || -> std::io::Result<()> {
        let mut f = std::fs::File::create(&tmp)?;
        std::io::Write::write_all(&mut f, bytes)?;
        if durable {
            f.sync_all()?;
        }
        drop(f);
        std::fs::rename(&tmp, path)?;
        if durable {
            // The rename itself is durable once the folder is.
            std::fs::File::open(parent.unwrap_or(Path::new(".")))?.sync_all()?;
        }
        Ok(())
    };
    if let Err(e) = write() {
        let _ = std::fs::remove_file(&tmp);
        return Err(werr(e));
    }
    Ok(())
}

/// Removes from `dir` the temporary files of [`write_atomic`]/[`write_durable`] left by a
/// writer that no longer runs (`<name>.<pid>.<n>.tmp` with no live process `pid`: one killed
/// mid-write); returns how many. Another live process's temporaries are kept.
pub fn remove_dead_temps(dir: &Path) -> usize {
    remove_left_by_dead(dir, |name| {
        let mut parts = name.strip_suffix(".tmp")?.rsplitn(3, '.');
        let (n, pid, _) = (parts.next()?, parts.next()?, parts.next()?);
        n.parse::<u64>().ok()?;
        pid.parse().ok()
    })
    .len()
}

/// Removes the entries of `dir` (files, or folders with their contents) whose name `owner`
/// maps to the pid of a process that no longer runs (never this process's); returns their
/// paths. Linux: a live pid has `/proc/<pid>`.
pub fn remove_left_by_dead(dir: &Path, owner: impl Fn(&str) -> Option<u32>) -> Vec<PathBuf> {
    let Ok(rd) = std::fs::read_dir(dir) else {
        return Vec::new();
    };
    let mut removed = Vec::new();
    for e in rd.flatten() {
        let Some(pid) = owner(&e.file_name().to_string_lossy()) else {
            continue;
        };
        if pid == std::process::id() || Path::new(&format!("/proc/{pid}")).exists() {
            continue;
        }
        let p = e.path();
        let gone = if p.is_dir() {
            std::fs::remove_dir_all(&p)
        } else {
            std::fs::remove_file(&p)
        };
        if gone.is_ok() {
            removed.push(p);
        }
    }
    removed
}

/// The crate version every output file carries, e.g. `0.1.0`.
pub const CRATE_VERSION: &str = env!("CARGO_PKG_VERSION");

/// The header cells every output CSV ends with (what produced the file).
pub const PROVENANCE_HEADER: &str = "spec_hash,crate_version";

/// The cells under [`PROVENANCE_HEADER`]: `spec_hash` (the spec's content hash, or `none` for
/// runs without a spec, such as the test envs) and [`CRATE_VERSION`]; no leading comma.
pub fn provenance(spec_hash: &str) -> String {
    format!("{spec_hash},{CRATE_VERSION}")
}

/// Reads a whole file as UTF-8.
pub fn read_to_string(path: &Path) -> Result<String> {
    std::fs::read_to_string(path).map_err(|source| Error::Read {
        path: path.to_path_buf(),
        source,
    })
}

/// The fixed float format of every CSV: 6 decimals, `-0` printed as `0`, non-finite as
/// `nan`/`inf`/`-inf`. Byte comparison of CSVs relies on this.
pub fn f6(x: f64) -> String {
    fixed(x, 6)
}

/// The fixed format with `decimals` decimals (see [`f6`]).
pub fn fixed(x: f64, decimals: usize) -> String {
    if x.is_nan() {
        return "nan".into();
    }
    if x.is_infinite() {
        return if x > 0.0 { "inf".into() } else { "-inf".into() };
    }
    let s = format!("{x:.decimals$}");
    if s.starts_with('-') && s[1..].bytes().all(|b| b == b'0' || b == b'.') {
        s[1..].to_string()
    } else {
        s
    }
}

/// Scientific format with 9 significant decimals (`{:.9e}`), for values spanning many
/// magnitudes (losses, learning rates).
pub fn e9(x: f64) -> String {
    if x.is_nan() {
        return "nan".into();
    }
    format!("{x:.9e}")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn atomic_and_durable_writes_leave_the_bytes_and_no_temporary_file() {
        let d = std::env::temp_dir().join(format!("ductbench-io-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        for (i, durable) in [false, true].into_iter().enumerate() {
            let p = d.join(format!("sub/f{i}.bin"));
            let w = if durable { write_durable } else { write_atomic };
            w(&p, b"first").unwrap();
            w(&p, b"second").unwrap();
            assert_eq!(std::fs::read(&p).unwrap(), b"second");
            // A write that cannot be renamed into place (the target is a folder) fails and
            // removes its temporary file.
            let dir_target = d.join(format!("sub/dir{i}"));
            std::fs::create_dir_all(dir_target.join("x")).unwrap();
            assert!(w(&dir_target, b"data").is_err());
        }
        let tmp: Vec<_> = std::fs::read_dir(d.join("sub"))
            .unwrap()
            .flatten()
            .filter(|e| e.file_name().to_string_lossy().ends_with(".tmp"))
            .collect();
        assert!(tmp.is_empty(), "{tmp:?}");
        let _ = std::fs::remove_dir_all(&d);
    }

    #[test]
    fn dead_writers_temporaries_are_removed_and_live_ones_kept() {
        let d = std::env::temp_dir().join(format!("ductbench-temps-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        // pid 4194304 is above Linux's largest (2^22): never a live process.
        let dead = d.join("ckpt-20.state.4194304.0.tmp");
        let live = d.join(format!("run.id.{}.3.tmp", std::process::id()));
        let other = d.join("notes.tmp");
        for p in [&dead, &live, &other] {
            std::fs::write(p, b"x").unwrap();
        }
        assert_eq!(remove_dead_temps(&d), 1);
        assert!(!dead.exists() && live.exists() && other.exists());
        let _ = std::fs::remove_dir_all(&d);
    }
}

/// The memory the OS says a new allocation can have now (`MemAvailable` of
/// `/proc/meminfo`), bytes; `None` where it cannot be read (then nothing is refused).
pub fn mem_available_bytes() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = text.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let kib: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib * 1024)
}

/// Refuses (exit 2, naming `field` of `path`) a run that would hold `bytes` in memory when
/// the machine has less available: better a clear error at the start than the OOM killer an
/// hour in. An admission check only: it never changes a result.
pub fn check_memory(path: &Path, field: &str, value: String, bytes: u64) -> Result<()> {
    match mem_available_bytes() {
        Some(avail) if bytes > avail => Err(Error::Invalid {
            path: path.to_path_buf(),
            field: field.to_string(),
            value,
            allowed: format!(
                "a size that fits in memory: it needs ≈{:.1} GiB, this machine has {:.1} GiB \
                 available",
                bytes as f64 / (1u64 << 30) as f64,
                avail as f64 / (1u64 << 30) as f64
            ),
        }),
        _ => Ok(()),
    }
}

#[cfg(test)]
mod memory_tests {
    #[test]
    fn a_size_beyond_the_machine_is_refused_naming_the_field() {
        if super::mem_available_bytes().is_none() {
            eprintln!("skipped: /proc/meminfo is not readable here");
            return;
        }
        let e = super::check_memory(
            std::path::Path::new("s.toml"),
            "sac.buffer_size",
            "1".into(),
            u64::MAX / 2,
        )
        .unwrap_err();
        assert!(e.to_string().contains("sac.buffer_size"), "{e}");
        assert_eq!(e.exit_code(), 2);
        assert!(super::check_memory(std::path::Path::new("s.toml"), "x", "1".into(), 1).is_ok());
    }
}
