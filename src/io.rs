//! Output helpers: atomic file writes (no partial output files) and fixed float formatting.

use crate::error::{Error, Result};
use std::path::Path;

/// Writes `bytes` to `path` atomically: to a temporary file beside it first
/// (`<name>.<pid>.<n>.tmp`, unique per process and call, so concurrent writers never share
/// one), then renamed over `path`. Creates parent dirs. On any error the temporary file is
/// removed.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    static COUNTER: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    let werr = |source| Error::Write {
        path: path.to_path_buf(),
        source,
    };
    if let Some(parent) = path.parent() {
        if !parent.as_os_str().is_empty() {
            std::fs::create_dir_all(parent).map_err(werr)?;
        }
    }
    let n = COUNTER.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let mut tmp = path.as_os_str().to_owned();
    tmp.push(format!(".{}.{n}.tmp", std::process::id()));
    let done = std::fs::write(&tmp, bytes).and_then(|_| std::fs::rename(&tmp, path));
    if let Err(e) = done {
        let _ = std::fs::remove_file(&tmp);
        return Err(werr(e));
    }
    Ok(())
}

/// The crate version every output file carries (SPEC §2), e.g. `0.1.0`.
pub const CRATE_VERSION: &str = env!("CARGO_PKG_VERSION");

/// The header cells every output CSV ends with (SPEC §2: what produced the file).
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
