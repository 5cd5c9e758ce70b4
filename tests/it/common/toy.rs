//! Small [`Env`]s whose answer is known, for testing learners (PPO here, SAC too).
//!
//! * [`PointMass`]: a 1-D point mass pushed toward the origin. Reward `1 − x²/4` per step,
//!   terminated when `|x| > 2`, truncated after `steps` steps (default 50). A policy that
//!   brings the mass to the origin and holds it earns close to `steps`.
//! * [`Balance`]: an inverted pendulum balanced near upright (no swing-up). Reward 1 per step,
//!   terminated when `|θ| > 0.6` rad, truncated after `steps` steps (default 200). Doing
//!   nothing falls within about 40 steps; a balancing policy earns `steps`.
//!
//! Initial states come from the episode's `InitState` (training) or `EvalInit` (evaluation)
//! stream. Actions are clipped to [−1, 1].
#![allow(dead_code)] // each test crate uses some of the tasks

use ductbench::base::seed::Component;
use ductbench::env::{Env, EpisodeKey, Step};
use ductbench::learn::policy::MeanPolicy;
use serde::{Deserialize, Serialize};

/// State of the toy envs: position-like `x`, velocity-like `v`, step count `t`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ToyState {
    /// Position (m) or angle (rad).
    pub x: f64,
    /// Velocity (m/s) or angular velocity (rad/s).
    pub v: f64,
    /// Steps taken in this episode.
    pub t: u32,
}

/// 1-D point mass to the origin (see the module docs).
#[derive(Clone, Debug, PartialEq)]
pub struct PointMass {
    /// Episode length in steps (default 50).
    pub steps: u32,
    /// Control step, s (default 0.1).
    pub dt: f64,
    /// Acceleration at |a| = 1, m/s² (default 2).
    pub accel: f64,
}

impl Default for PointMass {
    fn default() -> Self {
        PointMass {
            steps: 50,
            dt: 0.1,
            accel: 2.0,
        }
    }
}

impl Env for PointMass {
    type State = ToyState;
    fn obs_dim(&self) -> usize {
        2
    }
    fn act_dim(&self) -> usize {
        1
    }
    fn reset(&self, key: &EpisodeKey) -> ToyState {
        let mut s = key.stream(Component::InitState, Component::EvalInit);
        ToyState {
            x: s.range(-1.5, 1.5),
            v: s.range(-0.5, 0.5),
            t: 0,
        }
    }
    fn observe(&self, s: &ToyState, obs: &mut [f32]) {
        obs[0] = s.x as f32;
        obs[1] = s.v as f32;
    }
    fn step(&self, s: &ToyState, action: &[f32]) -> (ToyState, Step) {
        let a = (action[0] as f64).clamp(-1.0, 1.0);
        let v = s.v + self.accel * a * self.dt;
        let x = s.x + v * self.dt;
        let t = s.t + 1;
        let out = x.abs() > 2.0;
        let reward = if out { 0.0 } else { 1.0 - x * x / 4.0 };
        let next = ToyState { x, v, t };
        (
            next,
            Step {
                reward,
                terminated: out,
                truncated: !out && t >= self.steps,
            },
        )
    }
}

/// Inverted-pendulum balance (see the module docs): `θ̈ = (g/l)·sin θ + gain·a`.
#[derive(Clone, Debug, PartialEq)]
pub struct Balance {
    /// Episode length in steps (default 200).
    pub steps: u32,
    /// Control step, s (default 0.02).
    pub dt: f64,
    /// g/l, 1/s² (default 9.81).
    pub g_over_l: f64,
    /// Angular acceleration at |a| = 1, rad/s² (default 15).
    pub gain: f64,
}

impl Default for Balance {
    fn default() -> Self {
        Balance {
            steps: 200,
            dt: 0.02,
            g_over_l: 9.81,
            gain: 15.0,
        }
    }
}

impl Env for Balance {
    type State = ToyState;
    fn obs_dim(&self) -> usize {
        2
    }
    fn act_dim(&self) -> usize {
        1
    }
    fn reset(&self, key: &EpisodeKey) -> ToyState {
        let mut s = key.stream(Component::InitState, Component::EvalInit);
        ToyState {
            x: s.range(-0.15, 0.15),
            v: s.range(-0.3, 0.3),
            t: 0,
        }
    }
    fn observe(&self, s: &ToyState, obs: &mut [f32]) {
        obs[0] = s.x as f32;
        obs[1] = (s.v / 5.0) as f32;
    }
    fn step(&self, s: &ToyState, action: &[f32]) -> (ToyState, Step) {
        let a = (action[0] as f64).clamp(-1.0, 1.0);
        let acc = self.g_over_l * libm::sin(s.x) + self.gain * a;
        let v = s.v + acc * self.dt;
        let x = s.x + v * self.dt;
        let t = s.t + 1;
        let fell = x.abs() > 0.6;
        let next = ToyState { x, v, t };
        (
            next,
            Step {
                reward: 1.0,
                terminated: fell,
                truncated: !fell && t >= self.steps,
            },
        )
    }
}

/// Mean undiscounted return of `policy`'s mean action over evaluation episodes
/// `0..episodes` (keys `EpisodeKey::eval(master, i)`), each run to its end (at most
/// `max_steps` steps).
pub fn eval_return<E: Env>(
    env: &E,
    policy: &MeanPolicy,
    master: u64,
    episodes: u64,
    max_steps: u64,
) -> f64 {
    let (od, ad) = (env.obs_dim(), env.act_dim());
    let mut obs = vec![0.0f32; od];
    let mut act = vec![0.0f32; ad];
    let mut total = 0.0;
    for i in 0..episodes {
        let mut s = env.reset(&EpisodeKey::eval(master, i));
        for _ in 0..max_steps {
            env.observe(&s, &mut obs);
            policy.act(&obs, &mut act);
            let (n, st) = env.step(&s, &act);
            total += st.reward;
            s = n;
            if st.terminated || st.truncated {
                break;
            }
        }
    }
    total / episodes as f64
}
