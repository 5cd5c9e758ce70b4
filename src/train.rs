//! Training driver (in progress).
use crate::error::{Error, Result};
use crate::eval::Policy;
use std::path::Path;
/// Loads a saved policy file.
pub fn load_policy_file(path: &Path) -> Result<Box<dyn Policy>> {
    Err(Error::Usage(format!("{}: saved policies are not supported yet", path.display())))
}
/// SVG of the best evaluation episode of checkpoint `ck` of the run in `dir`.
pub fn best_trajectory_svg(_spec: &crate::spec::Spec, dir: &Path, _seed: u64, ck: u64, _title: &str) -> Result<String> {
    Err(Error::Usage(format!("{}: checkpoint {ck}: saved policies are not supported yet", dir.display())))
}
