//! Speed measurement (`ductbench bench`): workloads and their baselines, kept out of the
//! library modules they measure.

pub mod env;
pub mod nn;
pub mod sac;
