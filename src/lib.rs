//! # ductbench
//!
//! A deterministic, seed-addressable reproduction harness for Tayar et al., "Autonomous UAV
//! Flight Navigation in Confined Spaces: A Reinforcement Learning Approach": a Crazyflie 2
//! learns with PPO and SAC to fly through procedurally generated square ducts.
//!
//! **Determinism contract**: same spec + same master seed ⇒ byte-identical CSV
//! output across runs, thread counts and x86_64 machines. All randomness comes from
//! [`base::seed`] streams addressed by (component, env index, episode index); transcendental
//! functions come from `libm`; every float reduction has a fixed order written in the source;
//! nothing that produces numbers dispatches on CPU features.
//!
//! **Layers.** Each folder is a layer and imports only the layers listed before it:
//! [`base`] (errors, hashing, seed streams, math, four-lane f64, output, validation, the
//! checkpoint codec) → [`sim`] (duct geometry, collision, quadrotor dynamics: pure, no time) →
//! [`nn`] (the deterministic MLP engine) → [`env`] (the trait algorithms see, and its
//! vectorised batch) → [`flight`] (the duct-flight task: MDP, its spec sections, the scripted
//! pilot; it knows no learner) → [`learn`] (policy, scaler, run folder, PPO and SAC with their
//! `train` drivers; it sees only the env trait) → [`experiment`] (the bench spec that assembles
//! the sections, profiles, evaluation, goldens, statistics, report) → [`bench`] and [`cli`].
//! No import points up a layer, and no two files import each other, directly or in a circle.
//!
//! # Examples
//!
//! A duct, and the centerline's distance to its walls (pure geometry):
//!
//! ```
//! use ductbench::sim::duct::{Duct, DuctSpec};
//! let duct = Duct::for_index(&DuctSpec::default(), 20250822, 0).unwrap();
//! let (p, _segment) = duct.centerline_point(0.5);
//! assert!(duct.signed_distance(p) > 0.0 && duct.num_segments() >= 2);
//! ```
//!
//! One control step of the dynamics at hover speed (a pure function of state, command and
//! parameters):
//!
//! ```
//! use ductbench::base::math::Vec3;
//! use ductbench::sim::dynamics::{DynamicsSpec, Model, QuadrotorParams, State};
//! let params = QuadrotorParams::crazyflie2();
//! let model = Model::new(&params, &DynamicsSpec::default());
//! let s0 = State::at_rest(Vec3::new(0.0, 0.0, 1.0), &params);
//! let s1 = model.step(s0, [params.hover_rpm; 4], &[]);
//! assert!(s1.is_finite() && (s1.p.z - 1.0).abs() < 1e-3);
//! ```
//!
//! One env step of the duct-flight task from a bench spec:
//!
//! ```
//! use ductbench::env::{Env, EpisodeKey};
//! use ductbench::experiment::spec::Spec;
//! use ductbench::flight::DuctFlight;
//! let spec = Spec::load(std::path::Path::new("bench-spec/ci-ppo.toml")).unwrap();
//! let env = DuctFlight::new(&spec.flight());
//! let s0 = env.reset(&EpisodeKey::train(20250822, 0, 0));
//! let (_s1, step) = env.step(&s0, &[0.0; 4]);
//! assert!(step.reward.is_finite() && !step.terminated);
//! ```
//!
//! A policy (here the scripted pilot) evaluated on the spec's evaluation ducts:
//!
//! ```
//! use ductbench::experiment::{eval::evaluate, spec::Spec};
//! use ductbench::flight::{pilot::Pilot, DuctFlight};
//! let spec = Spec::load(std::path::Path::new("bench-spec/ci-scripted.toml")).unwrap();
//! let env = DuctFlight::new(&spec.flight());
//! let (metrics, episodes) = evaluate(&env, &Pilot::new(&env), 20250822);
//! assert_eq!(episodes.len(), spec.eval.episodes as usize);
//! assert!(metrics.finish_rate > 0.0);
//! ```
#![warn(missing_docs)]

pub mod base;
#[cfg(feature = "bench")]
pub mod bench;
#[cfg(feature = "cli")]
pub mod cli;
pub mod env;
pub mod experiment;
pub mod flight;
pub mod learn;
pub mod nn;
pub mod sim;
