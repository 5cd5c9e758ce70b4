//! `ductbench dynamics` (in progress).

use crate::error::{Error, Result};

/// Arguments of `ductbench dynamics`.
#[derive(Debug, clap::Args)]
pub struct DynamicsArgs {}

/// Runs `ductbench dynamics`.
pub fn run(_args: DynamicsArgs) -> Result<()> {
    Err(Error::Usage("`ductbench dynamics` is not implemented yet".into()))
}
