//! # ductbench
//!
//! A deterministic, seed-addressable reproduction harness for Tayar et al., "Autonomous UAV
//! Flight Navigation in Confined Spaces: A Reinforcement Learning Approach": a Crazyflie 2
//! learns with PPO and SAC to fly through procedurally generated square ducts.
//!
//! **Determinism contract**: same spec + same master seed ⇒ byte-identical CSV
//! output across runs, thread counts and x86_64 machines. All randomness comes from
//! [`seed`] streams addressed by (component, env index, episode index); transcendental
//! functions come from `libm`; every float reduction has a fixed order written in the source;
//! nothing that produces numbers dispatches on CPU features.
//!
//! Layout: [`duct`] and [`collision`] (pure geometry), [`dynamics`] (pure function of state,
//! action, params), [`env`](mod@env) (the trait) and [`flight`] (the duct-flight MDP), [`batch`] (the
//! vectorised env), [`pilot`] (scripted controller), [`eval`] (metrics), [`nn`] (deterministic
//! MLP engine), [`ppo`] and [`sac`] (learners), [`spec`] (bench-spec files), [`export`] (a policy as C).
#![warn(missing_docs)]

pub mod base;
pub mod bench;
pub mod cli;
pub mod env;
pub mod experiment;
pub mod flight;
pub mod learn;
pub mod nn;
pub mod sim;
