//! `ductbench fly` (in progress).

use crate::error::{Error, Result};

/// Arguments of `ductbench fly`.
#[derive(Debug, clap::Args)]
pub struct FlyArgs {}

/// Runs `ductbench fly`.
pub fn run(_args: FlyArgs) -> Result<()> {
    Err(Error::Usage("`ductbench fly` is not implemented yet".into()))
}
