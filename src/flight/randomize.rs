//! `[randomize]`: domain randomisation of training episodes. Each training episode draws its own
//! airframe, motors, sensing, latency and start from the `Randomize` seed stream at the
//! episode's address (env, episode), so a draw is a pure function of the episode key: the same
//! in training, in `ductbench fly --training-env` and from Python. Evaluation episodes are never
//! randomised (they fly the spec's model, with its `[perturb]`).
//!
//! Every range is `[lo, hi]`, drawn uniformly; `lo == hi` fixes the value. The section is off
//! by default and left out of the spec hash while off. The default ranges and their sources are
//! on each field.
//!
//! Why a randomised batch steps nearly as fast as a nominal one (`bench env --randomize`), with
//! the same bytes: a draw is made once per episode, at the reset, into the allocation of the
//! env's previous draw (no allocation per episode); what a step reads of it (the lane model's
//! 64 bytes, σ per block, the noise stream, the flags) is its first two cache lines, the only
//! ones the batch prefetches, and the step's per-lane terms are formed from those values with
//! the model's own operations; the drawn values themselves are not kept (they are a pure
//! function of the key); each block of four envs looks its draws up once; and the noise is
//! one ChaCha block per env step, four blocks at once in AVX2 with both register sets
//! interleaved and the Irwin–Hall sums taken in the blocks' registers.

use crate::base::seed::Component;
use crate::base::validate::Section;
use crate::env::EpisodeKey;
use crate::flight::obs::OBS_BLOCKS;
use crate::sim::dynamics::{DynamicsSpec, LaneModel, Model, QuadrotorParams};
use serde::{Deserialize, Serialize};

/// `[randomize]`: per-episode ranges (training episodes only).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RandomizeSpec {
    /// Randomise training episodes (default false).
    pub on: bool,
    /// Mass scale (default [0.85, 1.15]: rl-tools' Crazyflie model carries an SD-card deck,
    /// an SD card and a Flow deck v2, 3.6 g on 27 g = +13%, rounded up to 15%, the same below).
    /// The hover speed of the action map stays nominal.
    pub mass_scale: [f64; 2],
    /// Inertia scale, all three axes together (default [0.85, 1.15]: mass's range; our choice).
    pub inertia_scale: [f64; 2],
    /// Thrust coefficient scale (default [0.9, 1.1]: our choice; no Crazyflie spread of kf is
    /// published in the sources we read).
    pub kf_scale: [f64; 2],
    /// Yaw-torque coefficient scale (default [0.9, 1.1]: kf's range; our choice).
    pub km_scale: [f64; 2],
    /// First-order motor time constant, s; the lag is on when the drawn value is > 0 (default
    /// [0, 0.08]: from Genesis' instantaneous rotors to above rl-tools' Crazyflie rising time
    /// constant 0.0555 s and utiasDSL drone-models' Crazyflie 2.1 Brushless 1/15.42 s = 0.065 s).
    pub motor_time_constant_s: [f64; 2],
    /// Observation noise σ per observation block (p_rel, unit direction to the waypoint, q,
    /// body velocity, body rates, last action), each drawn in `[0, max]`, observation units
    /// (default [0.01, 0.01, 0.01, 0.01, 0.01, 0]: the robustness suite's `obs-noise`, 2–6× the
    /// position and velocity noise of quad-swarm-rl's Crazyflie sensor model, 5 mm and 1 cm/s).
    pub observation_noise_std_max: [f64; 6],
    /// Action latency, control steps, drawn uniformly from `lo..=hi`, each 0 or 1 (default
    /// [0, 1]: rl-tools budgets ≈ 6.3 ms from the IMU to the policy on a Crazyflie, within one
    /// 10 ms step).
    pub action_latency_steps: [u32; 2],
    /// Start position offset across the duct, m: each of the two cross-section axes uniform in
    /// `[−x, x]` (default 0.05: our choice, a quarter of learning-to-fly's ±0.2 m, which would
    /// touch the walls of a 0.5 m duct).
    pub start_offset_m: f64,
    /// Start tilt, degrees: about a uniformly drawn horizontal body axis, uniform in `[0, x]`
    /// (default 10: our choice; learning-to-fly draws up to 90° in free space).
    pub start_tilt_deg: f64,
    /// Start velocity added to the spec's start, m/s: each world axis uniform in `[−x, x]`
    /// (default 0.3: our choice; learning-to-fly draws ±1 m/s in free space).
    pub start_velocity_m_s: f64,
}

impl Default for RandomizeSpec {
    fn default() -> Self {
        RandomizeSpec {
            on: false,
            mass_scale: [0.85, 1.15],
            inertia_scale: [0.85, 1.15],
            kf_scale: [0.9, 1.1],
            km_scale: [0.9, 1.1],
            motor_time_constant_s: [0.0, 0.08],
            observation_noise_std_max: [0.01, 0.01, 0.01, 0.01, 0.01, 0.0],
            action_latency_steps: [0, 1],
            start_offset_m: 0.05,
            start_tilt_deg: 10.0,
            start_velocity_m_s: 0.3,
        }
    }
}

/// The uniforms one draw consumes, in this order: mass, inertia, kf, km, motor time
/// constant, the six noise σ, latency, the two offsets, the tilt axis, the tilt, the three
/// velocity components.
const DRAW_UNIFORMS: usize = 19;

/// The [`DRAW_UNIFORMS`] uniforms of `key`'s draw: [`Stream::uniform`](crate::base::seed::Stream::uniform)
/// in order from the start of its `Randomize` stream (each from two words, low first: 53 bits
/// times 2⁻⁵³), its first four blocks computed at once (a reset is frequent; a stream's set-up
/// costs more).
fn draw_uniforms(key: &EpisodeKey) -> [f64; DRAW_UNIFORMS] {
    let id = crate::base::seed::StreamId {
        component: Component::Randomize,
        env: key.env,
        episode: key.episode,
    };
    let at = crate::base::seed::BlockAt {
        key: crate::base::seed::chacha_key(key.master),
        stream: id.pack(),
        block: 0,
    };
    let b = crate::base::seed::block4(
        [0, 1, 2, 3].map(|k| crate::base::seed::BlockAt { block: k, ..at }),
    );
    let word = |i: usize| b[i / 16][i % 16] as u64;
    std::array::from_fn(|i| {
        let x = word(2 * i) | (word(2 * i + 1) << 32);
        (x >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    })
}

/// What one training episode drew (the [`RandomizeSpec`] draw of its key).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct EpisodeParams {
    /// Mass scale.
    pub mass_scale: f64,
    /// Inertia scale.
    pub inertia_scale: f64,
    /// kf scale.
    pub kf_scale: f64,
    /// km scale.
    pub km_scale: f64,
    /// Motor time constant, s (0: no lag).
    pub motor_time_constant_s: f64,
    /// Observation noise σ per block, observation units.
    pub observation_noise_std: [f64; 6],
    /// Action latency, control steps.
    pub action_latency_steps: u32,
    /// Start offset along the first segment's two cross-section axes, m.
    pub start_offset_m: [f64; 2],
    /// Start tilt axis, the angle of the horizontal body axis from body x, rad.
    pub start_tilt_axis_rad: f64,
    /// Start tilt, rad.
    pub start_tilt_rad: f64,
    /// Start velocity added, world frame, m/s.
    pub start_velocity_m_s: [f64; 3],
}

/// The column names of [`EpisodeParams::row`], in order.
pub const PARAM_COLUMNS: [&str; 18] = [
    "mass_scale",
    "inertia_scale",
    "kf_scale",
    "km_scale",
    "motor_time_constant_s",
    "obs_noise_std_0",
    "obs_noise_std_1",
    "obs_noise_std_2",
    "obs_noise_std_3",
    "obs_noise_std_4",
    "obs_noise_std_5",
    "action_latency_steps",
    "start_offset_u_m",
    "start_offset_w_m",
    "start_tilt_axis_rad",
    "start_tilt_rad",
    "start_velocity_x_m_s",
    "start_velocity_y_m_s",
];

impl EpisodeParams {
    /// The values in [`PARAM_COLUMNS`] order, then the z velocity (19 values).
    pub fn values(&self) -> [f64; 19] {
        let o = &self.observation_noise_std;
        [
            self.mass_scale,
            self.inertia_scale,
            self.kf_scale,
            self.km_scale,
            self.motor_time_constant_s,
            o[0],
            o[1],
            o[2],
            o[3],
            o[4],
            o[5],
            self.action_latency_steps as f64,
            self.start_offset_m[0],
            self.start_offset_m[1],
            self.start_tilt_axis_rad,
            self.start_tilt_rad,
            self.start_velocity_m_s[0],
            self.start_velocity_m_s[1],
            self.start_velocity_m_s[2],
        ]
    }

    /// The column names of [`values`](Self::values): [`PARAM_COLUMNS`] and
    /// `start_velocity_z_m_s`.
    pub fn columns() -> Vec<&'static str> {
        let mut c = PARAM_COLUMNS.to_vec();
        c.push("start_velocity_z_m_s");
        c
    }
}

/// A training episode's draw with what the env steps with: its dynamics model, the noise σ per
/// observation block and its latency.
#[derive(Clone, Debug, PartialEq)]
#[repr(C, align(64))]
pub struct EpisodeDraw {
    // What a step reads comes first, in two cache lines (`HOT_BYTES`, which a batch
    // prefetches); the model after it. The drawn values themselves are
    // [`RandomizeSpec::params`] of the key, a pure function, made again where needed.
    /// The lane step's values of `model`.
    pub(crate) lane: LaneModel,
    /// The episode's noise stream, `RandomizeObsNoise` at (env, episode), packed (its ChaCha
    /// key is [`crate::base::seed::chacha_key`] of the key's master seed).
    pub noise_stream: u64,
    /// σ per observation block ([`OBS_BLOCKS`] order; `params.observation_noise_std`).
    pub obs_noise_std: [f64; OBS_BLOCKS.len()],
    /// Whether the episode's observations are noisy (some σ > 0; else no noise is added).
    pub noise: bool,
    /// One step of action latency.
    pub latency: bool,
    /// The episode's model (the spec's, scaled; motor lag on when its time constant is > 0).
    pub model: Model,
}

impl EpisodeDraw {
    /// The bytes from the start that a step reads (everything before `model`).
    pub(crate) const HOT_BYTES: usize = std::mem::offset_of!(EpisodeDraw, model);
}

impl RandomizeSpec {
    /// Checks ranges (field names relative to the section).
    pub fn validate(&self, v: &mut Section) {
        let pair = |v: &mut Section, name: &str, r: [f64; 2], lo: f64, hi: f64, unit: &str| {
            v.range(&format!("{name}[0]"), r[0], lo, hi, unit);
            v.range(&format!("{name}[1]"), r[1], lo, hi, unit);
            v.check(
                name,
                r[0] <= r[1],
                format!("[{}, {}]", r[0], r[1]),
                "a range [lo, hi] with lo <= hi",
            );
        };
        pair(
            v,
            "mass_scale",
            self.mass_scale,
            0.5,
            2.0,
            "(× the spec's mass)",
        );
        pair(
            v,
            "inertia_scale",
            self.inertia_scale,
            0.5,
            2.0,
            "(× the spec's inertia)",
        );
        pair(v, "kf_scale", self.kf_scale, 0.5, 2.0, "(× the spec's kf)");
        pair(v, "km_scale", self.km_scale, 0.0, 2.0, "(× the spec's km)");
        pair(
            v,
            "motor_time_constant_s",
            self.motor_time_constant_s,
            0.0,
            1.0,
            "s",
        );
        for (i, (name, _)) in OBS_BLOCKS.iter().enumerate() {
            v.range(
                &format!("observation_noise_std_max[{i}]"),
                self.observation_noise_std_max[i],
                0.0,
                10.0,
                &format!("(observation units of block {name})"),
            );
        }
        let [l0, l1] = self.action_latency_steps;
        v.int_range("action_latency_steps[0]", l0 as u64, 0, 1);
        v.int_range("action_latency_steps[1]", l1 as u64, 0, 1);
        v.check(
            "action_latency_steps",
            l0 <= l1,
            format!("[{l0}, {l1}]"),
            "a range [lo, hi] with lo <= hi",
        );
        v.range("start_offset_m", self.start_offset_m, 0.0, 1.0, "m");
        v.range("start_tilt_deg", self.start_tilt_deg, 0.0, 60.0, "degrees");
        v.range(
            "start_velocity_m_s",
            self.start_velocity_m_s,
            0.0,
            5.0,
            "m/s",
        );
    }

    /// The draw of training episode `key` (evaluation keys are never randomised: `None`, as
    /// while the section is off).
    pub fn params(&self, key: &EpisodeKey) -> Option<EpisodeParams> {
        if !self.on || key.eval {
            return None;
        }
        let u = draw_uniforms(key);
        let r = |range: [f64; 2], x: f64| range[0] + (range[1] - range[0]) * x;
        let sym = |max: f64, x: f64| max * (2.0 * x - 1.0);
        let [l0, l1] = self.action_latency_steps;
        let latency = l0 + ((u[11] * (l1 - l0 + 1) as f64) as u32).min(l1 - l0);
        Some(EpisodeParams {
            mass_scale: r(self.mass_scale, u[0]),
            inertia_scale: r(self.inertia_scale, u[1]),
            kf_scale: r(self.kf_scale, u[2]),
            km_scale: r(self.km_scale, u[3]),
            motor_time_constant_s: r(self.motor_time_constant_s, u[4]),
            observation_noise_std: std::array::from_fn(|b| {
                self.observation_noise_std_max[b] * u[5 + b]
            }),
            action_latency_steps: latency,
            start_offset_m: [
                sym(self.start_offset_m, u[12]),
                sym(self.start_offset_m, u[13]),
            ],
            start_tilt_axis_rad: core::f64::consts::TAU * u[14],
            start_tilt_rad: self.start_tilt_deg.to_radians() * u[15],
            start_velocity_m_s: [
                sym(self.start_velocity_m_s, u[16]),
                sym(self.start_velocity_m_s, u[17]),
                sym(self.start_velocity_m_s, u[18]),
            ],
        })
    }

    /// [`params`](Self::params) with the model and noise the env steps with.
    pub fn draw(
        &self,
        key: &EpisodeKey,
        vehicle: &QuadrotorParams,
        dynamics: &DynamicsSpec,
    ) -> Option<EpisodeDraw> {
        let params = self.params(key)?;
        Some(Self::draw_of(key, &params, vehicle, dynamics))
    }

    /// The model and noise of the episode `key` that drew `params` (its [`params`](Self::params)).
    pub fn draw_of(
        key: &EpisodeKey,
        params: &EpisodeParams,
        vehicle: &QuadrotorParams,
        dynamics: &DynamicsSpec,
    ) -> EpisodeDraw {
        let mut v = vehicle.clone();
        v.mass_kg *= params.mass_scale;
        v.inertia_kg_m2 = v.inertia_kg_m2.map(|j| j * params.inertia_scale);
        v.kf *= params.kf_scale;
        v.km *= params.km_scale;
        let mut d = dynamics.clone();
        if params.motor_time_constant_s > 0.0 {
            d.motor_lag = true;
            d.motor_time_constant_s = params.motor_time_constant_s;
        }
        let noise_id = crate::base::seed::StreamId {
            component: Component::RandomizeObsNoise,
            env: key.env,
            episode: key.episode,
        };
        let model = Model::new(&v, &d);
        EpisodeDraw {
            lane: model.lane_model(),
            noise_stream: noise_id.pack(),
            obs_noise_std: params.observation_noise_std,
            noise: params.observation_noise_std.iter().any(|&x| x > 0.0),
            latency: params.action_latency_steps > 0,
            model,
        }
    }
}

#[cfg(test)]
mod tests {
    use crate::flight::randomize::*;

    #[test]
    fn the_draws_uniforms_are_the_streams_own() {
        for (m, e, ep) in [
            (0u64, 0u32, 0u64),
            (20250822, 1023, 77),
            (u64::MAX, 65535, 1 << 39),
        ] {
            let key = EpisodeKey::train(m, e, ep);
            let mut s = crate::base::seed::stream(m, Component::Randomize, e, ep);
            let want: Vec<u64> = (0..DRAW_UNIFORMS).map(|_| s.uniform().to_bits()).collect();
            let got: Vec<u64> = draw_uniforms(&key).iter().map(|x| x.to_bits()).collect();
            assert_eq!(got, want);
        }
    }
}
