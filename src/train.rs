//! Training driver (in progress).
use crate::error::{Error, Result};
use crate::eval::Policy;
use std::path::Path;
/// Loads a saved policy file.
pub fn load_policy_file(path: &Path) -> Result<Box<dyn Policy>> {
    Err(Error::Usage(format!("{}: saved policies are not supported yet", path.display())))
}
