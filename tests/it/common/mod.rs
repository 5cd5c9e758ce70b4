//! Helpers shared by the integration tests.

pub mod toy;

use std::path::Path;

/// Renames the `crate_version` column inside a checkpoint state's stored copy of
/// `train.csv` (the first `spec_hash,crate_version` in the file: train.csv is stored before
/// checkpoints.csv) and recomputes the file's trailing FNV-1a 64, so the state reads back
/// as one written by a version with other train.csv columns.
pub fn rename_stored_train_column(state: &Path) {
    let mut bytes = std::fs::read(state).unwrap();
    let pat = b"spec_hash,crate_version";
    let at = bytes
        .windows(pat.len())
        .position(|w| w == pat)
        .expect("the stored train.csv header");
    bytes[at..at + pat.len()].copy_from_slice(b"spec_hash,crate_versioX");
    let body = bytes.len() - 8;
    let h = ductbench::base::hash::fnv1a64(&bytes[..body]);
    bytes[body..].copy_from_slice(&h.to_le_bytes());
    std::fs::write(state, &bytes).unwrap();
}
