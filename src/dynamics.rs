//! Quadrotor rigid-body dynamics (SPEC §4): a pure function of state, command and params.

use crate::spec::Validator;
use serde::{Deserialize, Serialize};

/// `[vehicle]`: physical constants of the airframe (default [`QuadrotorParams::crazyflie2`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct QuadrotorParams {
    /// Mass, kg (CF2X 0.027).
    pub mass_kg: f64,
    /// Principal inertia diag(Ixx, Iyy, Izz), kg·m² (CF2X 1.4e-5, 1.4e-5, 2.17e-5).
    pub inertia_kg_m2: [f64; 3],
    /// Rotor positions in the body frame (x forward, z up), m.
    pub rotor_positions_m: [[f64; 3]; 4],
    /// Thrust coefficient, N/rpm² (CF2X 3.16e-10).
    pub kf: f64,
    /// Yaw-torque coefficient, N·m/rpm² (CF2X 7.94e-12).
    pub km: f64,
    /// Spin direction per rotor, ±1 (CF2X −1, +1, −1, +1).
    pub spin: [f64; 4],
    /// Gravity, m/s² (Genesis default 9.81).
    pub gravity_m_s2: f64,
    /// Hover speed ω_hover, rpm (14468.43 = √(m·9.8/(4kf)), as Genesis' example).
    pub hover_rpm: f64,
    /// Collision cylinder radius, m (URDF 0.06).
    pub collision_radius_m: f64,
    /// Collision cylinder length, m (URDF 0.025).
    pub collision_length_m: f64,
}

impl Default for QuadrotorParams {
    fn default() -> Self {
        Self::crazyflie2()
    }
}

impl QuadrotorParams {
    /// The Crazyflie 2.x in X configuration, as Genesis and gym-pybullet-drones' cf2x.urdf.
    pub fn crazyflie2() -> Self {
        QuadrotorParams {
            mass_kg: 0.027,
            inertia_kg_m2: [1.4e-5, 1.4e-5, 2.17e-5],
            rotor_positions_m: [
                [0.028, -0.028, 0.0],
                [-0.028, -0.028, 0.0],
                [-0.028, 0.028, 0.0],
                [0.028, 0.028, 0.0],
            ],
            kf: 3.16e-10,
            km: 7.94e-12,
            spin: [-1.0, 1.0, -1.0, 1.0],
            gravity_m_s2: 9.81,
            hover_rpm: 14468.429183500699,
            collision_radius_m: 0.06,
            collision_length_m: 0.025,
        }
    }

    /// Checks ranges; `at` is the section's dotted path.
    pub fn validate(&self, v: &mut Validator, at: &str) {
        v.positive(&format!("{at}.mass_kg"), self.mass_kg, "kg");
        for (i, j) in self.inertia_kg_m2.iter().enumerate() {
            v.positive(&format!("{at}.inertia_kg_m2[{i}]"), *j, "kg·m²");
        }
        v.positive(&format!("{at}.kf"), self.kf, "N/rpm²");
        v.non_negative(&format!("{at}.km"), self.km, "N·m/rpm²");
        for (i, s) in self.spin.iter().enumerate() {
            v.check(&format!("{at}.spin[{i}]"), *s == 1.0 || *s == -1.0, s, "allowed -1 or 1");
        }
        v.non_negative(&format!("{at}.gravity_m_s2"), self.gravity_m_s2, "m/s²");
        v.positive(&format!("{at}.hover_rpm"), self.hover_rpm, "rpm");
        v.positive(&format!("{at}.collision_radius_m"), self.collision_radius_m, "m");
        v.positive(&format!("{at}.collision_length_m"), self.collision_length_m, "m");
    }
}

/// The integrator.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Integrator {
    /// Semi-implicit Euler with substeps, as Genesis (default).
    #[default]
    Euler,
    /// Classic fourth-order Runge–Kutta over each substep.
    Rk4,
}

/// `[dynamics]`: integration and optional effects (all effects off by default, as Genesis).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DynamicsSpec {
    /// Control step, s (default 0.01).
    pub dt_s: f64,
    /// Physics substeps per control step, rotor forces held (default 2).
    pub substeps: u32,
    /// `"euler"` (default) or `"rk4"`.
    pub integrator: Integrator,
    /// Action map gain: ω = (1 + gain·a)·ω_hover (default 0.8; paper Eq. 3).
    pub action_gain: f64,
    /// First-order motor lag on (default false).
    pub motor_lag: bool,
    /// Motor time constant T, s (default 0.15, learning-to-fly).
    pub motor_time_constant_s: f64,
    /// Linear drag on (default false; gym-pybullet-drones' formula).
    pub drag: bool,
    /// Drag coefficients [xy, z], N/(m/s · rad/s) (default cf2x.urdf 9.1785e-7, 10.311e-7).
    pub drag_coeff: [f64; 2],
    /// Ground effect generalised to every duct wall on (default false).
    pub wall_effect: bool,
    /// Ground-effect coefficient (default cf2x.urdf 11.36859).
    pub ground_effect_coeff: f64,
    /// Propeller radius, m (default cf2x.urdf 2.31348e-2).
    pub prop_radius_m: f64,
    /// Ground-effect height clip, m (default 0.03776, gym-pybullet-drones).
    pub ground_effect_min_height_m: f64,
}

impl Default for DynamicsSpec {
    fn default() -> Self {
        DynamicsSpec {
            dt_s: 0.01,
            substeps: 2,
            integrator: Integrator::Euler,
            action_gain: 0.8,
            motor_lag: false,
            motor_time_constant_s: 0.15,
            drag: false,
            drag_coeff: [9.1785e-7, 10.311e-7],
            wall_effect: false,
            ground_effect_coeff: 11.36859,
            prop_radius_m: 2.31348e-2,
            ground_effect_min_height_m: 0.03776,
        }
    }
}

impl DynamicsSpec {
    /// Checks ranges; `at` is the section's dotted path.
    pub fn validate(&self, v: &mut Validator, at: &str) {
        v.range_open_lo(&format!("{at}.dt_s"), self.dt_s, 0.0, 1.0, "s");
        v.int_range(&format!("{at}.substeps"), self.substeps as u64, 1, 1000);
        v.range(&format!("{at}.action_gain"), self.action_gain, 0.0, 1.0, "");
        v.positive(&format!("{at}.motor_time_constant_s"), self.motor_time_constant_s, "s");
        v.non_negative(&format!("{at}.drag_coeff[0]"), self.drag_coeff[0], "");
        v.non_negative(&format!("{at}.drag_coeff[1]"), self.drag_coeff[1], "");
        v.non_negative(&format!("{at}.ground_effect_coeff"), self.ground_effect_coeff, "");
        v.positive(&format!("{at}.prop_radius_m"), self.prop_radius_m, "m");
        v.positive(&format!("{at}.ground_effect_min_height_m"), self.ground_effect_min_height_m, "m");
    }
}
