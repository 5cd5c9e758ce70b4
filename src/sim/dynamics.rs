//! Quadrotor rigid-body dynamics (the Crazyflie 2.x as Genesis models it): a pure function of
//! state, command and params.
//!
//! Conventions: SI units, rotor speeds in rpm (as Genesis and the URDF's `kf`, `km`); world z
//! up; body x forward, z up (thrust axis); the quaternion (w first) rotates body-frame vectors
//! into the world frame; angular velocity is in the body frame.
//!
//! Model (rotor command held over the control step, as Genesis' zero-order hold):
//! - rotor i thrust `f_i = kf·ω_i²·(1 + wall_i)` along body z at `r_i`; yaw torque
//!   `km·ω_i²·spin_i` about body z (Genesis `kernel_set_drone_rpm`);
//! - body torque `τ = Σ r_i × (0, 0, f_i) + (0, 0, Σ km·ω_i²·spin_i)`;
//! - `v̇ = (R·(0, 0, Σf_i) + drag)/m − g·ẑ`, `ω̇ = J⁻¹(τ − c·ω − ω × Jω)` with the angular
//!   damping `c` (Genesis `morphs.Drone`'s default, 2.7e-7 N·m·s/rad), `q̇ = ½ q ⊗ (0, ω)`;
//! - optional first-order motor lag `ω̇_i = (cmd_i − ω_i)/T`, linear drag and the wall effect
//!   (see [`Model::wrench`]).
//!
//! Integrators ([`Integrator`]):
//! - `genesis` (default): Genesis 1.4.5's free-body update under its default integrator
//!   (`approximate_implicitfast`, `func_midpoint_free_body` in its rigid solver), which this
//!   model reproduces to ≤ 1e-9 m and ≤ 1e-8° over 3 s against Genesis run in f64, on
//!   single-axis and multi-axis motion alike (the nine fixtures under `tests/fixtures/genesis/`).
//!   The wrench is computed once per control step, at the state when the rpm are set, and held
//!   **in the world frame** over the substeps (`set_propellers_rpm` stores a world-frame force
//!   and torque about the centre of mass). Each substep h, with τ_b that torque in the current
//!   body frame, solves the implicit midpoint rule with the damping implicit and the
//!   gyroscopic term at the **midpoint rate** ω_m = (ω + ω')/2,
//!   `(J + c·h)·(ω' − ω)/h = τ_b − c·ω − ω_m × (J·ω_m)`, for ω_m by Newton's method (a fixed
//!   [`NEWTON_ITERATIONS`] steps after an explicit first estimate, so every machine runs the
//!   same operations), then `ω' = 2ω_m − ω`, `v' = v + h·F/m`, `p' = p + h·v'` and
//!   `q' = q ⊗ exp(h·ω_m)`.
//! - `euler`: semi-implicit Euler with the rotor wrench re-evaluated in the body frame on every
//!   substep (v and ω first, then p with the new v, then `q ← q ⊗ exp(ω'·h)` with the new body
//!   rates; damping and gyroscopic term explicit), as Genesis' `integrator=Euler` free joint but
//!   without the world-frame hold.
//! - `rk4`: classic RK4 on the whole state over each substep (learning-to-fly), the wrench
//!   re-evaluated at every stage.
//!
//! The quaternion is renormalised after every substep.
//!
//! Determinism: f64 throughout, no `mul_add`, transcendentals only via `libm`; the hot path has
//! no allocation. The scalar and the four-lane step share one generic midpoint solve
//! (`base::lanes::Lane`), so their bits agree. The gyroscopic term is explicit in `euler` (as
//! gym-pybullet-drones' `DYN`): stable while `h·|ω|·|I_z − I_x|/I_x` stays well below 1
//! (|ω| ≲ 300 rad/s for the CF2X at h = 5 ms), far beyond what a flying Crazyflie reaches.
//!
//! Cost: the Newton solve (two 3×3 solves per substep) is measured by `ductbench bench env`
//! against a build with the old-rate term (README, *Speed*).

// Per-rotor loops index several parallel [_; 4] arrays; `for i in 0..4` is the clearest form.
#![allow(clippy::needless_range_loop)]

use crate::base::lanes::Lane;

mod lanes;
use crate::base::math::{Quat, Vec3};
use crate::base::validate::Section;
pub(crate) use lanes::{LaneModel, Params4, State4};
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
    /// Angular damping on each body rate, torque `−c·ω`, N·m·s/rad (default 2.7e-7: Genesis
    /// `morphs.Drone`, `default_base_ang_damping_scale` 1e-5 × the mass; 0 switches it off).
    pub angular_damping_n_m_s_rad: f64,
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
            angular_damping_n_m_s_rad: 2.7e-7,
            collision_radius_m: 0.06,
            collision_length_m: 0.025,
        }
    }

    /// Checks ranges (field names relative to the section).
    pub fn validate(&self, v: &mut Section) {
        v.positive("mass_kg", self.mass_kg, "kg");
        for (i, j) in self.inertia_kg_m2.iter().enumerate() {
            v.positive(&format!("inertia_kg_m2[{i}]"), *j, "kg·m²");
        }
        v.positive("kf", self.kf, "N/rpm²");
        v.non_negative("km", self.km, "N·m/rpm²");
        for (i, s) in self.spin.iter().enumerate() {
            v.check(
                &format!("spin[{i}]"),
                *s == 1.0 || *s == -1.0,
                s,
                "allowed -1 or 1",
            );
        }
        v.non_negative("gravity_m_s2", self.gravity_m_s2, "m/s²");
        v.positive("hover_rpm", self.hover_rpm, "rpm");
        v.non_negative(
            "angular_damping_n_m_s_rad",
            self.angular_damping_n_m_s_rad,
            "N·m·s/rad",
        );
        v.positive("collision_radius_m", self.collision_radius_m, "m");
        v.positive("collision_length_m", self.collision_length_m, "m");
    }
}

/// The integrator (`[dynamics] integrator`; see the module doc for each update).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Integrator {
    /// `"genesis"` (default): Genesis 1.4.5's default free-body update
    /// (`approximate_implicitfast`): world-frame wrench hold over the substeps, semi-implicit
    /// translation, the implicit midpoint rule for the body rate (damping implicit, gyroscopic
    /// term at the midpoint rate, solved by Newton), attitude by the midpoint rate.
    #[default]
    Genesis,
    /// `"euler"`: semi-implicit Euler with the wrench re-evaluated in the body frame on each
    /// substep, damping and gyroscopic term explicit, and the attitude turned by the new body
    /// rate (Genesis' `integrator=Euler` without the world-frame hold).
    Euler,
    /// `"rk4"`: classic fourth-order Runge–Kutta on the whole state over each substep, the
    /// wrench re-evaluated at every stage (learning-to-fly).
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
    /// `"genesis"` (default), `"euler"` or `"rk4"` (see [`Integrator`]).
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
            integrator: Integrator::Genesis,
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
    /// One line naming the model (integrator and its source, step, damping, the effects that
    /// are on), for a report's provenance.
    pub fn describe(&self, vehicle: &QuadrotorParams) -> String {
        let model = match self.integrator {
            Integrator::Genesis => {
                "genesis (Genesis 1.4.5 free body: world-frame wrench hold, implicit midpoint \
                 rule with the gyroscopic term at the midpoint rate)"
            }
            Integrator::Euler => "euler (semi-implicit Euler, body-frame wrench per substep)",
            Integrator::Rk4 => "rk4 (classic Runge-Kutta per substep)",
        };
        let mut s = format!(
            "{model}; dt {} s x {} substeps; angular damping {:e} N·m·s/rad",
            self.dt_s, self.substeps, vehicle.angular_damping_n_m_s_rad
        );
        for (on, name) in [
            (self.motor_lag, "motor lag"),
            (self.drag, "drag"),
            (self.wall_effect, "wall effect"),
        ] {
            if on {
                s.push_str("; ");
                s.push_str(name);
                s.push_str(" on");
            }
        }
        s
    }

    /// Checks ranges (field names relative to the section).
    pub fn validate(&self, v: &mut Section) {
        v.range_open_lo("dt_s", self.dt_s, 0.0, 1.0, "s");
        v.int_range("substeps", self.substeps as u64, 1, 1000);
        v.range("action_gain", self.action_gain, 0.0, 1.0, "");
        v.positive("motor_time_constant_s", self.motor_time_constant_s, "s");
        v.non_negative("drag_coeff[0]", self.drag_coeff[0], "");
        v.non_negative("drag_coeff[1]", self.drag_coeff[1], "");
        v.non_negative("ground_effect_coeff", self.ground_effect_coeff, "");
        v.positive("prop_radius_m", self.prop_radius_m, "m");
        v.positive(
            "ground_effect_min_height_m",
            self.ground_effect_min_height_m,
            "m",
        );
    }
}

/// A wall plane for the wall effect: the points `x` with `(x − point)·normal = 0`, world frame.
/// `normal` is unit length and points into free space (towards the vehicle).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WallPlane {
    /// A point on the plane, m (world).
    pub point: Vec3,
    /// Unit normal pointing into free space (world).
    pub normal: Vec3,
}

impl WallPlane {
    /// Builds a plane; `normal` is normalised here.
    pub fn new(point: Vec3, normal: Vec3) -> WallPlane {
        WallPlane {
            point,
            normal: normal.normalize(),
        }
    }
}

/// The vehicle state. `Copy`, 17 f64.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct State {
    /// Position of the centre of mass, m (world).
    pub p: Vec3,
    /// Velocity, m/s (world).
    pub v: Vec3,
    /// Attitude, unit quaternion rotating body vectors into the world frame.
    pub q: Quat,
    /// Angular velocity, rad/s (body frame).
    pub w: Vec3,
    /// Actual rotor speeds, rpm. With motor lag off, [`Model::step`] sets them to the command.
    pub rpm: [f64; 4],
}

impl State {
    /// At rest at `p`, level, rotors at `params.hover_rpm`.
    pub fn at_rest(p: Vec3, params: &QuadrotorParams) -> State {
        State {
            p,
            v: Vec3::ZERO,
            q: Quat::IDENTITY,
            w: Vec3::ZERO,
            rpm: [params.hover_rpm; 4],
        }
    }

    /// True when every component is finite.
    pub fn is_finite(&self) -> bool {
        self.p.is_finite()
            && self.v.is_finite()
            && self.q.is_finite()
            && self.w.is_finite()
            && self.rpm.iter().all(|r| r.is_finite())
    }
}

/// Time derivative of a [`State`] (same units per second).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Derivative {
    /// ṗ = v, m/s (world).
    pub p_dot: Vec3,
    /// v̇, m/s² (world).
    pub v_dot: Vec3,
    /// q̇ = ½ q ⊗ (0, ω), 1/s.
    pub q_dot: Quat,
    /// ω̇, rad/s² (body).
    pub w_dot: Vec3,
    /// Rotor acceleration, rpm/s (zero with motor lag off).
    pub rpm_dot: [f64; 4],
}

/// External force and torque on the vehicle for given rotor speeds (no gyroscopic term).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Wrench {
    /// Total force, N (world): thrust + gravity + drag.
    pub force: Vec3,
    /// Rotor torque about the centre of mass, N·m (body): Σ r_i × F_i + yaw torques.
    pub torque: Vec3,
    /// Per-rotor thrust including the wall effect, N.
    pub thrust: [f64; 4],
}

/// [`QuadrotorParams`] and [`DynamicsSpec`] with everything that can be precomputed
/// (J⁻¹, 1/m, `(2/h)(J + c·h)`, substep length, per-rotor torque arms, lag factors). Build once, step many times;
/// `Copy` and free of heap data.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Model {
    h: f64,
    substeps: u32,
    integrator: Integrator,
    mass: f64,
    inv_mass: f64,
    g: f64,
    inertia: Vec3,
    inv_inertia: Vec3,
    damping: f64,
    mid_a: Vec3,
    gyro_d: Vec3,
    newton: u32,
    rotor: [Vec3; 4],
    kf: f64,
    km: f64,
    spin: [f64; 4],
    yaw: [f64; 4],
    hover_rpm: f64,
    gain_rpm: f64,
    motor_lag: bool,
    lag_alpha: f64,
    lag_alpha_step: f64,
    inv_t: f64,
    drag: bool,
    drag_k: Vec3,
    wall_effect: bool,
    ge_c: f64,
    ge_hmin: f64,
}

/// Newton steps of the `genesis` midpoint solve after its explicit first estimate, fixed (no
/// stopping rule), so every machine and every lane does the same operations. Two reach the
/// root to the last bits of f64 at every rate a flying Crazyflie has (|ω| ≲ 50 rad/s: the step
/// h·|ω|·|J_z − J_x|/J_x is then ≲ 0.1, and each step squares the relative error).
pub const NEWTON_ITERATIONS: u32 = 2;

/// rpm → rad/s.
const RPM_TO_RAD_S: f64 = 2.0 * std::f64::consts::PI / 60.0;

impl Model {
    /// Precomputes the model. `params` and `spec` are assumed validated.
    pub fn new(params: &QuadrotorParams, spec: &DynamicsSpec) -> Model {
        let substeps = spec.substeps.max(1);
        let h = spec.dt_s / substeps as f64;
        let inertia = Vec3::from_array(params.inertia_kg_m2);
        let t = spec.motor_time_constant_s;
        let r = spec.prop_radius_m;
        let c = params.angular_damping_n_m_s_rad;
        Model {
            h,
            substeps,
            integrator: spec.integrator,
            mass: params.mass_kg,
            inv_mass: 1.0 / params.mass_kg,
            g: params.gravity_m_s2,
            inertia,
            inv_inertia: Vec3::new(1.0 / inertia.x, 1.0 / inertia.y, 1.0 / inertia.z),
            damping: c,
            mid_a: Vec3::new(
                2.0 / h * (inertia.x + c * h),
                2.0 / h * (inertia.y + c * h),
                2.0 / h * (inertia.z + c * h),
            ),
            gyro_d: Vec3::new(
                inertia.z - inertia.y,
                inertia.x - inertia.z,
                inertia.y - inertia.x,
            ),
            newton: NEWTON_ITERATIONS,
            rotor: params.rotor_positions_m.map(Vec3::from_array),
            kf: params.kf,
            km: params.km,
            spin: params.spin,
            yaw: [0, 1, 2, 3].map(|i| params.km * params.spin[i]),
            hover_rpm: params.hover_rpm,
            gain_rpm: spec.action_gain * params.hover_rpm,
            motor_lag: spec.motor_lag,
            lag_alpha: libm::exp(-h / t),
            lag_alpha_step: libm::exp(-spec.dt_s / t),
            inv_t: 1.0 / t,
            drag: spec.drag,
            drag_k: Vec3::new(spec.drag_coeff[0], spec.drag_coeff[0], spec.drag_coeff[1])
                * RPM_TO_RAD_S,
            wall_effect: spec.wall_effect,
            ge_c: spec.ground_effect_coeff * r * r / 16.0,
            ge_hmin: spec.ground_effect_min_height_m,
        }
    }

    /// This model with the `genesis` integrator's gyroscopic term taken at the substep's old
    /// rate (no Newton step: the solve's explicit first estimate, `ω × Jω` at ω), for showing
    /// what the midpoint term changes. Exact only while the rotation stays about one body axis.
    pub fn with_old_rate_gyroscopic_term(mut self) -> Model {
        self.newton = 0;
        self
    }

    /// Substep length `dt_s / substeps`, s.
    pub fn substep_s(&self) -> f64 {
        self.h
    }

    /// The paper's action map (Eq. 3): `ω_i = (1 + gain·clip(a_i, −1, 1))·ω_hover`, rpm.
    /// NaN maps to 0 (hover), so the state stays finite whatever the policy outputs.
    #[inline]
    pub fn action_to_rpm(&self, a: [f32; 4]) -> [f64; 4] {
        self.action_to_rpm_f64(a.map(f64::from))
    }

    /// [`action_to_rpm`](Self::action_to_rpm) of f64 actions (`ductbench dynamics` reads its
    /// action files as f64 decimals, as Genesis does). For an f32 action `a`, the same bits as
    /// `action_to_rpm(a)`: widening is exact and ±1 are representable in both.
    #[inline]
    pub fn action_to_rpm_f64(&self, a: [f64; 4]) -> [f64; 4] {
        a.map(|x| {
            let x = if x.is_nan() { 0.0 } else { x.clamp(-1.0, 1.0) };
            self.hover_rpm + self.gain_rpm * x
        })
    }

    /// Force and torque for rotor speeds `rpm` at state `s` (its `p`, `v`, `q`).
    ///
    /// **Drag** (when on): gym-pybullet-drones' `_drag` (BaseAviary.py) verbatim:
    /// `F = −(Σ_i 2π·ω_i/60)·c ⊙ v_world` with `c = [c_xy, c_xy, c_z]`, N (it applies the
    /// coefficients along the world axes; we use the current rotor speeds where it uses the
    /// previous step's). Acts at the centre of mass: no torque.
    ///
    /// **Wall effect** (when on; `walls` is ignored otherwise): gym-pybullet-drones'
    /// `_groundEffect`, `F_i = kf·ω_i²·GEC·(R/(4·h_i))²`, with `h_i` the distance of rotor i
    /// to the plane clipped below at `ground_effect_min_height_m`, generalised to every plane
    /// and weighted by `|n · z_body|`, the alignment of the wall normal with the rotor axis:
    /// `f_i = kf·ω_i²·(1 + Σ_walls |n·z_body|·GEC·R²/(16·h_i²))`. Our choice (neither Genesis
    /// nor the paper models it): a plane across the rotor axis raises thrust on either side,
    /// the outflow side (ground effect, Cheeseman–Bennett; gym-pybullet-drones' fit) or the
    /// inflow side (ceiling effect, measured as a thrust increase by Conyers, Rutherford and
    /// Valavanis, ICUAS 2019, who found side walls' effect negligible); we give both the
    /// ground-effect magnitude. So a level drone gains thrust near a floor or a ceiling and
    /// none from side walls. gym-pybullet-drones' cut-off for |roll| or |pitch| > π/2 is not
    /// needed: an inverted drone near a floor has it on its inflow side. The extra thrust acts
    /// at the rotor (so it also adds roll/pitch torque); the yaw torque is unchanged.
    #[inline]
    pub fn wrench(&self, s: &State, rpm: &[f64; 4], walls: &[WallPlane]) -> Wrench {
        let mut f = [0.0; 4];
        for i in 0..4 {
            f[i] = self.kf * rpm[i] * rpm[i];
        }
        if self.wall_effect && !walls.is_empty() {
            let mut boost = [0.0; 4];
            for wall in walls {
                let nb = s.q.inverse_rotate(wall.normal);
                let weight = nb.z.abs() * self.ge_c;
                if weight == 0.0 {
                    continue;
                }
                let d0 = (s.p - wall.point).dot(wall.normal);
                for i in 0..4 {
                    let hi = d0 + self.rotor[i].dot(nb);
                    let hi = if hi > self.ge_hmin { hi } else { self.ge_hmin };
                    boost[i] += weight / (hi * hi);
                }
            }
            for i in 0..4 {
                f[i] += f[i] * boost[i];
            }
        }
        let thrust = f[0] + f[1] + f[2] + f[3];
        let r = &self.rotor;
        // r × (0, 0, f) = (r_y f, −r_x f, 0).
        let torque = Vec3::new(
            r[0].y * f[0] + r[1].y * f[1] + r[2].y * f[2] + r[3].y * f[3],
            -(r[0].x * f[0] + r[1].x * f[1] + r[2].x * f[2] + r[3].x * f[3]),
            self.yaw[0] * rpm[0] * rpm[0]
                + self.yaw[1] * rpm[1] * rpm[1]
                + self.yaw[2] * rpm[2] * rpm[2]
                + self.yaw[3] * rpm[3] * rpm[3],
        );
        let mut force = s.q.body_z() * thrust;
        force.z -= self.mass * self.g;
        if self.drag {
            let sum = rpm[0] + rpm[1] + rpm[2] + rpm[3];
            force -= self.drag_k.mul_elem(s.v) * sum;
        }
        Wrench {
            force,
            torque,
            thrust: f,
        }
    }

    /// `τ − ω × Jω − c·ω`, N·m (body): the torque that accelerates the body rates.
    #[inline(always)]
    fn net_torque(&self, w: Vec3, torque: Vec3) -> Vec3 {
        let jw = self.inertia.mul_elem(w);
        torque - w.cross(jw) - w * self.damping
    }

    /// ω̇ = J⁻¹(τ − ω × Jω − c·ω), rad/s² (explicit).
    #[inline]
    fn angular_accel(&self, w: Vec3, torque: Vec3) -> Vec3 {
        self.net_torque(w, torque).mul_elem(self.inv_inertia)
    }

    /// The pure time derivative at `s` for rotor command `cmd` (rpm). The rotors act at
    /// `s.rpm` with motor lag on, at `cmd` otherwise.
    #[inline]
    pub fn derivative(&self, s: &State, cmd: &[f64; 4], walls: &[WallPlane]) -> Derivative {
        let (rpm, rpm_dot) = if self.motor_lag {
            let mut d = [0.0; 4];
            for i in 0..4 {
                d[i] = (cmd[i] - s.rpm[i]) * self.inv_t;
            }
            (s.rpm, d)
        } else {
            (*cmd, [0.0; 4])
        };
        let wr = self.wrench(s, &rpm, walls);
        let w = s.w;
        let q = s.q;
        // ½ q ⊗ (0, ω).
        let q_dot = Quat::new(
            -0.5 * (q.x * w.x + q.y * w.y + q.z * w.z),
            0.5 * (q.w * w.x + q.y * w.z - q.z * w.y),
            0.5 * (q.w * w.y - q.x * w.z + q.z * w.x),
            0.5 * (q.w * w.z + q.x * w.y - q.y * w.x),
        );
        Derivative {
            p_dot: s.v,
            v_dot: wr.force * self.inv_mass,
            q_dot,
            w_dot: self.angular_accel(w, wr.torque),
            rpm_dot,
        }
    }

    /// One control step: `substeps` substeps of `dt_s/substeps` with `cmd` (rpm) held.
    /// `walls` is read only when the wall effect is on. The returned quaternion is unit.
    #[inline]
    pub fn step(&self, s: State, cmd: [f64; 4], walls: &[WallPlane]) -> State {
        match self.integrator {
            Integrator::Genesis => self.step_genesis(s, &cmd, walls),
            Integrator::Euler => self.step_euler(s, &cmd, walls),
            Integrator::Rk4 => {
                let mut s = s;
                if !self.motor_lag {
                    s.rpm = cmd;
                }
                for _ in 0..self.substeps {
                    s = self.substep_rk4(&s, &cmd, walls);
                }
                s
            }
        }
    }

    /// Genesis' update: one wrench from the state at the step's start (rotor speeds after the
    /// motor lag over the whole step, when on; wall effect and drag, when on, from that state
    /// too), held in the world frame over the substeps.
    fn step_genesis(&self, mut s: State, cmd: &[f64; 4], walls: &[WallPlane]) -> State {
        s.rpm = self.rotor_speeds(&s.rpm, cmd);
        let wr = self.wrench(&s, &s.rpm, walls);
        let dv = wr.force * (self.inv_mass * self.h);
        let mut torque = wr.torque;
        for k in 0..self.substeps {
            let dq = self.genesis_update(&mut s, dv, torque);
            if k + 1 < self.substeps {
                // The held world-frame torque in the new body frame: R'ᵀ·R·τ = R(dq)ᵀ·τ.
                torque = dq.inverse_rotate(torque);
            }
        }
        s
    }

    /// One substep of Genesis' free-body update with velocity increment `dv` (world) and body
    /// torque `torque`; returns the attitude increment `dq` (`q' = q ⊗ dq`, renormalised).
    #[inline(always)]
    fn genesis_update(&self, s: &mut State, dv: Vec3, torque: Vec3) -> Quat {
        let h = self.h;
        let [x, y, z] = midpoint_rate(
            self.mid_a.to_array(),
            self.gyro_d.to_array(),
            self.damping,
            self.newton,
            s.w.to_array(),
            torque.to_array(),
        );
        let wm = Vec3::new(x, y, z);
        s.v += dv;
        s.p += s.v * h;
        let dq = exp_map(wm * h);
        s.q = s.q.mul(dq).normalize();
        s.w = wm * 2.0 - s.w;
        dq
    }

    fn step_euler(&self, mut s: State, cmd: &[f64; 4], walls: &[WallPlane]) -> State {
        for _ in 0..self.substeps {
            if self.motor_lag {
                // Exact solution of the first-order lag over the substep, taken first
                // (semi-implicit): the forces use the updated rotor speeds.
                for i in 0..4 {
                    s.rpm[i] = cmd[i] + (s.rpm[i] - cmd[i]) * self.lag_alpha;
                }
            } else {
                s.rpm = *cmd;
            }
            let wr = self.wrench(&s, &s.rpm, walls);
            self.euler_update(&mut s, wr.force, wr.torque);
        }
        s
    }

    /// Semi-implicit Euler (Genesis' `integrator=Euler` free joint): v, ω first (damping
    /// explicit); then p with the new v; then q ⊗ exp(ω' h) with the new body rate.
    #[inline(always)]
    fn euler_update(&self, s: &mut State, force: Vec3, torque: Vec3) {
        let h = self.h;
        let w_dot = self.angular_accel(s.w, torque);
        s.v += force * (self.inv_mass * h);
        s.w += w_dot * h;
        s.p += s.v * h;
        s.q = s.q.mul(exp_map(s.w * h)).normalize();
    }

    fn substep_rk4(&self, s: &State, cmd: &[f64; 4], walls: &[WallPlane]) -> State {
        let h = self.h;
        let k1 = self.derivative(s, cmd, walls);
        let k2 = self.derivative(&advance(s, &k1, 0.5 * h), cmd, walls);
        let k3 = self.derivative(&advance(s, &k2, 0.5 * h), cmd, walls);
        let k4 = self.derivative(&advance(s, &k3, h), cmd, walls);
        let c = h / 6.0;
        let comb3 = |a: Vec3, b: Vec3, cc: Vec3, d: Vec3| (a + (b + cc) * 2.0 + d) * c;
        let comb = |a: f64, b: f64, cc: f64, d: f64| (a + (b + cc) * 2.0 + d) * c;
        let mut n = *s;
        n.p += comb3(k1.p_dot, k2.p_dot, k3.p_dot, k4.p_dot);
        n.v += comb3(k1.v_dot, k2.v_dot, k3.v_dot, k4.v_dot);
        n.w += comb3(k1.w_dot, k2.w_dot, k3.w_dot, k4.w_dot);
        n.q = Quat::new(
            s.q.w + comb(k1.q_dot.w, k2.q_dot.w, k3.q_dot.w, k4.q_dot.w),
            s.q.x + comb(k1.q_dot.x, k2.q_dot.x, k3.q_dot.x, k4.q_dot.x),
            s.q.y + comb(k1.q_dot.y, k2.q_dot.y, k3.q_dot.y, k4.q_dot.y),
            s.q.z + comb(k1.q_dot.z, k2.q_dot.z, k3.q_dot.z, k4.q_dot.z),
        )
        .normalize();
        if self.motor_lag {
            for i in 0..4 {
                n.rpm[i] += comb(k1.rpm_dot[i], k2.rpm_dot[i], k3.rpm_dot[i], k4.rpm_dot[i]);
            }
        }
        n
    }
}

/// The midpoint body rate `ω_m = (ω + ω')/2` of one substep: the root of Genesis' implicit
/// midpoint residual
/// `f(ω_m) = (2/h)(J + c·h)(ω_m − ω) + ω_m × (J·ω_m) − (τ − c·ω)`,
/// from the explicit estimate (the gyroscopic term at the old rate) and then exactly
/// [`NEWTON_ITERATIONS`] full Newton steps with the Jacobian
/// `(2/h)(J + c·h) + [ω_m]×J − [J·ω_m]×`, each solved by Cramer's rule. Generic over the lane
/// type, so the scalar and the four-lane step run the same operations in the same order.
/// `a` = (2/h)(J + c·h), `d` = (J_z − J_y, J_x − J_z, J_y − J_x), `c` the damping.
#[inline(always)]
pub(crate) fn midpoint_rate<T: Lane>(
    a: [T; 3],
    d: [T; 3],
    c: T,
    newton: u32,
    w: [T; 3],
    tau: [T; 3],
) -> [T; 3] {
    let sp = T::splat;
    // τ' = τ − c·ω, the torque the midpoint equation balances.
    let t = [tau[0] - w[0] * c, tau[1] - w[1] * c, tau[2] - w[2] * c];
    // ω × Jω for diagonal J: (d_x ω_y ω_z, d_y ω_z ω_x, d_z ω_x ω_y).
    let gyro = |m: &[T; 3]| [d[0] * m[1] * m[2], d[1] * m[2] * m[0], d[2] * m[0] * m[1]];
    let g0 = gyro(&w);
    let mut m = [
        w[0] + (t[0] - g0[0]) / a[0],
        w[1] + (t[1] - g0[1]) / a[1],
        w[2] + (t[2] - g0[2]) / a[2],
    ];
    for _ in 0..newton {
        let g = gyro(&m);
        // −f(ω_m).
        let r = [
            t[0] - g[0] - a[0] * (m[0] - w[0]),
            t[1] - g[1] - a[1] * (m[1] - w[1]),
            t[2] - g[2] - a[2] * (m[2] - w[2]),
        ];
        // The Jacobian, rows [a_x, d_x ω_z, d_x ω_y], [d_y ω_z, a_y, d_y ω_x],
        // [d_z ω_y, d_z ω_x, a_z] (J diagonal, d = (J_z − J_y, J_x − J_z, J_y − J_x)).
        let (j01, j02) = (d[0] * m[2], d[0] * m[1]);
        let (j10, j12) = (d[1] * m[2], d[1] * m[0]);
        let (j20, j21) = (d[2] * m[1], d[2] * m[0]);
        // Cofactors of the first row, the determinant, then J⁻¹·r by Cramer's rule.
        let c00 = a[1] * a[2] - j12 * j21;
        let c01 = j12 * j20 - j10 * a[2];
        let c02 = j10 * j21 - a[1] * j20;
        let det = a[0] * c00 + j01 * c01 + j02 * c02;
        let inv = sp(1.0) / det;
        let dx =
            (r[0] * c00 + (j02 * j21 - j01 * a[2]) * r[1] + (j01 * j12 - j02 * a[1]) * r[2]) * inv;
        let dy =
            (c01 * r[0] + (a[0] * a[2] - j02 * j20) * r[1] + (j02 * j10 - a[0] * j12) * r[2]) * inv;
        let dz =
            (c02 * r[0] + (j01 * j20 - a[0] * j21) * r[1] + (a[0] * a[1] - j01 * j10) * r[2]) * inv;
        m = [m[0] + dx, m[1] + dy, m[2] + dz];
    }
    m
}

/// `s + d·h` (the quaternion is not renormalised: RK4 stages).
#[inline(always)]
fn advance(s: &State, d: &Derivative, h: f64) -> State {
    let mut rpm = s.rpm;
    for i in 0..4 {
        rpm[i] += d.rpm_dot[i] * h;
    }
    State {
        p: s.p + d.p_dot * h,
        v: s.v + d.v_dot * h,
        q: Quat::new(
            s.q.w + d.q_dot.w * h,
            s.q.x + d.q_dot.x * h,
            s.q.y + d.q_dot.y * h,
            s.q.z + d.q_dot.z * h,
        ),
        w: s.w + d.w_dot * h,
        rpm,
    }
}

/// The unit quaternion `exp(θ/2)` of rotation vector `theta` (rad): `(cos(|θ|/2),
/// sin(|θ|/2)·θ/|θ|)`. For |θ| < 0.1 rad both factors come from their Taylor series to
/// x⁴ (x = |θ|²/4), whose truncation error (< 3e-20) is below one ulp: no transcendental and
/// no division on the common path, and exact at θ = 0; otherwise `libm::sincos`.
#[inline(always)]
pub fn exp_map(theta: Vec3) -> Quat {
    let t2 = theta.norm2();
    let (c, s) = if t2 < 0.01 {
        let x = 0.25 * t2;
        let c = 1.0 + x * (-0.5 + x * (1.0 / 24.0 + x * (-1.0 / 720.0 + x * (1.0 / 40320.0))));
        let s = 0.5
            * (1.0
                + x * (-1.0 / 6.0
                    + x * (1.0 / 120.0 + x * (-1.0 / 5040.0 + x * (1.0 / 362880.0)))));
        (c, s)
    } else {
        let t = t2.sqrt();
        let (sn, cs) = libm::sincos(0.5 * t);
        (cs, sn / t)
    };
    Quat::new(c, theta.x * s, theta.y * s, theta.z * s)
}

/// [`Model::action_to_rpm`] without a prebuilt model.
pub fn action_to_rpm(a: [f32; 4], params: &QuadrotorParams, spec: &DynamicsSpec) -> [f64; 4] {
    let gain = spec.action_gain * params.hover_rpm;
    a.map(|x| {
        let x = if x.is_nan() {
            0.0
        } else {
            x.clamp(-1.0, 1.0) as f64
        };
        params.hover_rpm + gain * x
    })
}

/// [`Model::derivative`] without a prebuilt model (builds one: use [`Model`] in hot loops).
pub fn derivative(
    s: &State,
    cmd: &[f64; 4],
    params: &QuadrotorParams,
    spec: &DynamicsSpec,
    walls: &[WallPlane],
) -> Derivative {
    Model::new(params, spec).derivative(s, cmd, walls)
}

/// [`Model::step`] without a prebuilt model (builds one, a few divisions and an `exp`: use
/// [`Model`] in hot loops). Bit-identical to [`Model::step`].
pub fn step(
    s: State,
    cmd: [f64; 4],
    params: &QuadrotorParams,
    spec: &DynamicsSpec,
    walls: &[WallPlane],
) -> State {
    Model::new(params, spec).step(s, cmd, walls)
}

#[cfg(test)]
mod tests;
