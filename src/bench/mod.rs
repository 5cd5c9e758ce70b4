//! Speed measurement (`ductbench bench`): workloads and their baselines, kept out of the
//! library modules they measure.

pub mod env;
pub mod machine;
pub mod nn;
pub mod ppo;
pub mod sac;
pub mod shapes;
