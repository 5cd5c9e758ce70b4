//! What every command that runs a profile's (spec, seed) asks of its run folder: its identity
//! and whether it is complete (`reproduce`, `verify`, `run`, `report`).

use crate::experiment::spec::{Algo, Spec};
use crate::learn::runfolder::RunId;
use std::path::Path;

/// Is the run of `spec` in `dir` complete?
pub fn run_complete(spec: &Spec, dir: &Path) -> bool {
    match spec.algo {
        Algo::Scripted => dir.join("eval.csv").is_file(),
        _ => crate::learn::runfolder::is_complete(dir),
    }
}

/// The identity of the run of `spec` with `seed` ([`crate::learn::runfolder`]).
pub fn run_identity(spec: &Spec, seed: u64) -> RunId {
    RunId::new(
        &spec.hash(),
        seed,
        crate::experiment::report::algo_label(spec),
    )
}
