//! Deterministic MLP engine (in progress).
