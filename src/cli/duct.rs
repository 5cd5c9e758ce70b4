//! `ductbench duct` (in progress).

use crate::error::{Error, Result};

/// Arguments of `ductbench duct`.
#[derive(Debug, clap::Args)]
pub struct DuctArgs {}

/// Runs `ductbench duct`.
pub fn run(_args: DuctArgs) -> Result<()> {
    Err(Error::Usage("`ductbench duct` is not implemented yet".into()))
}
