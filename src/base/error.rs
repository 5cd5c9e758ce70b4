//! The crate's error type and the CLI's exit codes.
//!
//! Exit code 2: bad input (missing file, TOML syntax, unknown field, value out of range, bad
//! CLI values). Exit code 1: a check that ran and failed (e.g. `verify` found a difference) or
//! an I/O failure while writing.

use std::path::PathBuf;

/// Everything that can go wrong in ductbench.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A file could not be read.
    #[error("{path}: cannot read: {source}")]
    Read {
        /// The file.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// A file could not be written.
    #[error("{path}: cannot write: {source}")]
    Write {
        /// The file.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// A TOML/CSV/JSON input did not parse.
    #[error("{path}: {message}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// The parser's message (with line, column and field where known).
        message: String,
    },
    /// A value is out of its allowed range or inconsistent with another.
    #[error("{path}: field `{field}` = {value}: {allowed}")]
    Invalid {
        /// The file (or `<command line>`).
        path: PathBuf,
        /// Dotted field path, e.g. `duct.side_m`.
        field: String,
        /// The offending value as written.
        value: String,
        /// What is allowed.
        allowed: String,
    },
    /// A bad command-line combination not covered by clap.
    #[error("{0}")]
    Usage(String),
    /// A check ran and failed (e.g. golden mismatch).
    #[error("{0}")]
    CheckFailed(String),
    /// Stopped by a signal at a resume point ([`crate::base::stop`]).
    #[error("{message}")]
    Stopped {
        /// The signal number (SIGINT 2, SIGTERM 15).
        signal: i32,
        /// What stopped where, and how to continue.
        message: String,
    },
}

impl Error {
    /// Process exit code: 2 for bad input, 1 for failed checks and write errors, 128 + the signal
    /// for a stop on SIGINT/SIGTERM.
    pub fn exit_code(&self) -> i32 {
        match self {
            Error::Read { .. } | Error::Parse { .. } | Error::Invalid { .. } | Error::Usage(_) => 2,
            Error::Write { .. } | Error::CheckFailed(_) => 1,
            Error::Stopped { signal, .. } => 128 + signal,
        }
    }
}

/// Crate result alias.
pub type Result<T, E = Error> = std::result::Result<T, E>;
