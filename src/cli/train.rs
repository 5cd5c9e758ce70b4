//! `ductbench train` (in progress).

use crate::error::{Error, Result};

/// Arguments of `ductbench train`.
#[derive(Debug, clap::Args)]
pub struct TrainArgs {}

/// Runs `ductbench train`.
pub fn run(_args: TrainArgs) -> Result<()> {
    Err(Error::Usage(
        "`ductbench train` is not implemented yet".into(),
    ))
}
