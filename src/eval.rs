//! The evaluation protocol and checkpoint metrics (SPEC §7).

use crate::spec::Validator;
use serde::{Deserialize, Serialize};

/// `[eval]`: the evaluation protocol.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EvalSpec {
    /// Evaluation episodes (ducts) per checkpoint (default 20).
    pub episodes: u32,
}

impl Default for EvalSpec {
    fn default() -> Self {
        EvalSpec { episodes: 20 }
    }
}

impl EvalSpec {
    /// Checks ranges; `at` is the section's dotted path.
    pub fn validate(&self, v: &mut Validator, at: &str) {
        v.int_range(&format!("{at}.episodes"), self.episodes as u64, 1, 100_000);
    }
}
