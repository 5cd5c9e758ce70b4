//! Learning, seeing only the [`crate::env::Env`] trait: the policy and its observation scaler,
//! the run folder (identity, lock, checkpoints), PPO and SAC (each with its `train` driver),
//! and the export of a policy as C.

pub mod export;
pub mod policy;
pub mod ppo;
pub mod run;
pub mod runfolder;
pub mod sac;
pub mod scaler;
