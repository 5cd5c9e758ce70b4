//! Deterministic MLP engine (in progress).
/// (placeholder until the NN engine lands)
pub mod bench {
    /// Placeholder.
    pub fn run_bench(_json: bool, _quick: bool) -> crate::error::Result<()> {
        Err(crate::error::Error::Usage("bench nn: not built yet".into()))
    }
}
