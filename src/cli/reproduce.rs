//! `ductbench reproduce`, `verify`, `bless` (in progress).

use crate::error::{Error, Result};

/// Arguments of `ductbench reproduce`.
#[derive(Debug, clap::Args)]
pub struct ReproduceArgs {}
/// Arguments of `ductbench verify`.
#[derive(Debug, clap::Args)]
pub struct VerifyArgs {}
/// Arguments of `ductbench bless`.
#[derive(Debug, clap::Args)]
pub struct BlessArgs {}

/// Runs `ductbench reproduce`.
pub fn run_reproduce(_a: ReproduceArgs) -> Result<()> {
    Err(Error::Usage("not implemented yet".into()))
}
/// Runs `ductbench verify`.
pub fn run_verify(_a: VerifyArgs) -> Result<()> {
    Err(Error::Usage("not implemented yet".into()))
}
/// Runs `ductbench bless`.
pub fn run_bless(_a: BlessArgs) -> Result<()> {
    Err(Error::Usage("not implemented yet".into()))
}
