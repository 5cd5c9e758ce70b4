//! `ductbench bench` (in progress).

use crate::error::{Error, Result};

/// Arguments of `ductbench bench`.
#[derive(Debug, clap::Args)]
pub struct BenchArgs {}

/// Runs `ductbench bench`.
pub fn run(_args: BenchArgs) -> Result<()> {
    Err(Error::Usage("`ductbench bench` is not implemented yet".into()))
}
