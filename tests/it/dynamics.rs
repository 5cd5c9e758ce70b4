//! The quadrotor dynamics core: analytic checks, sign conventions, invariants. Parity with
//! Genesis' own trajectories is in `genesis_parity.rs`.
#![allow(clippy::needless_range_loop)]

use ductbench::base::math::{Quat, Vec3};
use ductbench::sim::dynamics::{
    action_to_rpm, exp_map, step, DynamicsSpec, Integrator, Model, QuadrotorParams, State,
    WallPlane,
};
use proptest::prelude::*;

fn cf2() -> QuadrotorParams {
    QuadrotorParams::crazyflie2()
}

/// The CF2X without angular damping (for the checks where a body rate must stay constant).
fn undamped() -> QuadrotorParams {
    QuadrotorParams {
        angular_damping_n_m_s_rad: 0.0,
        ..cf2()
    }
}

const ALL: [Integrator; 3] = [Integrator::Genesis, Integrator::Euler, Integrator::Rk4];

fn spec(integrator: Integrator) -> DynamicsSpec {
    DynamicsSpec {
        integrator,
        ..DynamicsSpec::default()
    }
}

fn rest() -> State {
    State::at_rest(Vec3::ZERO, &cf2())
}

fn run(model: &Model, mut s: State, cmd: [f64; 4], steps: usize) -> State {
    for _ in 0..steps {
        s = model.step(s, cmd, &[]);
    }
    s
}

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs().max(1e-300)
}

/// ω_hover is √(m·9.8/(4kf)) (Genesis' example) while gravity is 9.81: the net acceleration
/// a = 4kfω²/m − g ≈ −0.01 m/s² is constant (level, no torque). Semi-implicit Euler with
/// substep h: v_k = k·a·h, z_k = z_{k−1} + v_k·h, so z_N = a·h²·N(N+1)/2. For 10 s at
/// h = 5 ms (N = 2000): z = 50.025·a = −0.50025 m (the continuous ½at² would be −0.5 m).
#[test]
fn hover_rpm_for_9_8_drifts_down_by_the_euler_recurrence() {
    let p = cf2();
    for integ in [Integrator::Genesis, Integrator::Euler] {
        let m = Model::new(&p, &spec(integ));
        let w = action_to_rpm([0.0; 4], &p, &DynamicsSpec::default());
        assert_eq!(w, [p.hover_rpm; 4]);
        let a = 4.0 * p.kf * p.hover_rpm * p.hover_rpm / p.mass_kg - p.gravity_m_s2;
        assert!(rel(a, -0.01) < 1e-9, "a = {a}");
        let s = run(&m, rest(), w, 1000);
        let (h, n) = (0.005, 2000.0);
        let z = a * h * h * n * (n + 1.0) / 2.0;
        assert!(rel(s.p.z, z) < 1e-9, "{integ:?}: z = {} vs {z}", s.p.z);
        assert!((s.p.z - -0.50025).abs() < 1e-9, "z = {}", s.p.z);
        assert!(rel(s.v.z, a * 10.0) < 1e-9);
        assert_eq!((s.p.x, s.p.y), (0.0, 0.0));
        assert_eq!(s.q, Quat::IDENTITY);
        assert_eq!(s.w, Vec3::ZERO);
    }
}

#[test]
fn hover_rpm_for_9_81_stays_within_1e_9_m_for_10_s() {
    for integ in ALL {
        let mut p = cf2();
        p.hover_rpm = (p.mass_kg * 9.81 / (4.0 * p.kf)).sqrt();
        let sp = spec(integ);
        let m = Model::new(&p, &sp);
        let s = run(
            &m,
            State::at_rest(Vec3::ZERO, &p),
            action_to_rpm([0.0; 4], &p, &sp),
            1000,
        );
        assert!(s.p.norm() < 1e-9, "{integ:?}: drift {:?}", s.p);
    }
}

/// Rotors off: constant acceleration −g. Semi-implicit Euler gives z_N = −g·h²·N(N+1)/2, an
/// error of −½·g·h·t against −½gt²: first order, exactly halved with h. RK4 integrates a
/// quadratic exactly, so its free-fall error is rounding only; its fourth order is shown by
/// `convergence_orders_with_thrust_and_rotation` below.
#[test]
fn free_fall_matches_half_g_t_squared_to_the_integrators_order() {
    let g = 9.81;
    let t = 1.0;
    let mut errs = Vec::new();
    for substeps in [1u32, 2, 4] {
        let sp = DynamicsSpec {
            substeps,
            ..spec(Integrator::Euler)
        };
        let s = run(&Model::new(&cf2(), &sp), rest(), [0.0; 4], 100);
        let n = 100.0 * substeps as f64;
        let h = 0.01 / substeps as f64;
        assert!(rel(s.p.z, -g * h * h * n * (n + 1.0) / 2.0) < 1e-12);
        // Genesis' translation is the same semi-implicit recurrence.
        let sg = DynamicsSpec {
            substeps,
            ..spec(Integrator::Genesis)
        };
        let sg = run(&Model::new(&cf2(), &sg), rest(), [0.0; 4], 100);
        assert!(rel(sg.p.z, -g * h * h * n * (n + 1.0) / 2.0) < 1e-12);
        let err = s.p.z - (-0.5 * g * t * t);
        assert!(rel(err, -0.5 * g * h * t) < 1e-9, "err {err}");
        errs.push(err);
        let r = run(
            &Model::new(
                &cf2(),
                &DynamicsSpec {
                    substeps,
                    ..spec(Integrator::Rk4)
                },
            ),
            rest(),
            [0.0; 4],
            100,
        );
        assert!((r.p.z + 0.5 * g * t * t).abs() < 1e-12, "rk4 {}", r.p.z);
        assert!((r.v.z + g * t).abs() < 1e-12);
    }
    for w in errs.windows(2) {
        assert!(
            (w[0] / w[1] - 2.0).abs() < 1e-6,
            "Euler ratio {}",
            w[0] / w[1]
        );
    }
}

/// Equal rotors at 1.2 ω_hover, initial body rate ω about body x (a principal axis: no
/// gyroscopic or rotor torque, so ω stays constant and the attitude is a rotation by φ = ωt
/// about world x). With T/m = a: y(t) = −a(t − sin ωt/ω)/ω, z(t) = a(1 − cos ωt)/ω² − ½gt².
/// Halving the step divides the RK4 error by ~16 and the Euler error by ~2 (Genesis holds the
/// thrust direction over the whole control step, so substeps do not converge it). Undamped, so
/// the rate stays constant.
#[test]
fn convergence_orders_with_thrust_and_rotation() {
    let p = undamped();
    let om = 3.0;
    let w = p.hover_rpm * 1.2;
    let a = 4.0 * p.kf * w * w / p.mass_kg;
    let t = 1.0;
    let y = -a * (t - libm::sin(om * t) / om) / om;
    let z = a * (1.0 - libm::cos(om * t)) / (om * om) - 0.5 * p.gravity_m_s2 * t * t;
    for (integ, lo, hi) in [(Integrator::Rk4, 14.0, 18.0), (Integrator::Euler, 1.8, 2.2)] {
        let mut errs = Vec::new();
        for substeps in [1u32, 2, 4] {
            let sp = DynamicsSpec {
                substeps,
                ..spec(integ)
            };
            let mut s0 = State::at_rest(Vec3::ZERO, &p);
            s0.w = Vec3::new(om, 0.0, 0.0);
            let s = run(&Model::new(&p, &sp), s0, [w; 4], 100);
            assert_eq!(s.w, s0.w, "body rate must stay constant");
            assert!(s.p.x.abs() < 1e-15);
            errs.push(((s.p.y - y).powi(2) + (s.p.z - z).powi(2)).sqrt());
        }
        for e in errs.windows(2) {
            let r = e[0] / e[1];
            assert!(r > lo && r < hi, "{integ:?}: errors {errs:?}, ratio {r}");
        }
    }
}

#[test]
fn pure_collective_thrust_from_level_gives_no_rotation() {
    let p = cf2();
    for integ in ALL {
        let sp = spec(integ);
        let m = Model::new(&p, &sp);
        let cmd = action_to_rpm([0.3; 4], &p, &sp);
        let d = m.derivative(&rest(), &cmd, &[]);
        let az = 4.0 * p.kf * cmd[0] * cmd[0] / p.mass_kg - p.gravity_m_s2;
        assert_eq!(d.w_dot, Vec3::ZERO);
        assert_eq!((d.v_dot.x, d.v_dot.y), (0.0, 0.0));
        assert!(rel(d.v_dot.z, az) < 1e-13, "{} vs {az}", d.v_dot.z);
        let s = run(&m, rest(), cmd, 50);
        assert_eq!(s.q, Quat::IDENTITY);
        assert_eq!(s.w, Vec3::ZERO);
        assert_eq!((s.p.x, s.p.y), (0.0, 0.0));
        assert!(rel(s.v.z, az * 0.5) < 1e-12, "{integ:?}");
    }
}

/// Roll: the left rotors (2, 3 at +y) faster → ω_x > 0, right side down, drifts to −y.
/// Pitch: the front rotors (0, 3 at +x) faster → ω_y < 0, nose up, drifts to −x.
/// Yaw: the spin +1 rotors (1, 3) faster → τ_z = km·Σ spin_i ω_i² > 0 → ω_z > 0 (CCW seen from
/// above), as Genesis' τ = km·rpm²·spin.
#[test]
fn roll_pitch_yaw_commands_turn_the_right_way() {
    let p = cf2();
    let m = Model::new(&p, &DynamicsSpec::default());
    let d = 0.05f32;
    let go = |a: [f32; 4], n| run(&m, rest(), m.action_to_rpm(a), n);

    let s = go([-d, -d, d, d], 1);
    assert!(
        s.w.x > 0.0 && s.w.y.abs() < 1e-12 && s.w.z.abs() < 1e-12,
        "roll {:?}",
        s.w
    );
    let s = go([-d, -d, d, d], 20);
    assert!(
        s.q.body_z().y < 0.0 && s.v.y < 0.0,
        "roll tilt {:?}",
        s.q.body_z()
    );

    let s = go([d, -d, -d, d], 1);
    assert!(
        s.w.y < 0.0 && s.w.x.abs() < 1e-12 && s.w.z.abs() < 1e-12,
        "pitch {:?}",
        s.w
    );
    let s = go([d, -d, -d, d], 20);
    assert!(
        s.q.body_x().z > 0.0 && s.v.x < 0.0,
        "nose up {:?}",
        s.q.body_x()
    );

    let s = go([-d, d, -d, d], 1);
    assert!(
        s.w.z > 0.0 && s.w.x.abs() < 1e-12 && s.w.y.abs() < 1e-12,
        "yaw {:?}",
        s.w
    );
    let s = go([-d, d, -d, d], 20);
    assert!(s.q.body_x().y > 0.0, "yaw left {:?}", s.q.body_x());
}

#[test]
fn torques_match_r_cross_f_and_km() {
    let p = cf2();
    let m = Model::new(&p, &DynamicsSpec::default());
    let rpm = [12000.0, 15500.0, 17250.0, 13100.0];
    let mut s = rest();
    s.q = Quat::from_axis_angle(Vec3::new(0.3, -0.5, 0.8).normalize(), 0.7);
    s.w = Vec3::new(1.5, -2.0, 0.7);
    let wr = m.wrench(&s, &rpm, &[]);
    let mut tau = Vec3::ZERO;
    let mut thrust = 0.0;
    for i in 0..4 {
        let f = p.kf * rpm[i] * rpm[i];
        thrust += f;
        tau += Vec3::from_array(p.rotor_positions_m[i]).cross(Vec3::new(0.0, 0.0, f));
        tau += Vec3::new(0.0, 0.0, p.km * rpm[i] * rpm[i] * p.spin[i]);
        assert!(rel(wr.thrust[i], f) < 1e-15);
    }
    assert!(
        (wr.torque - tau).norm() <= 1e-12 * tau.norm(),
        "{:?} vs {tau:?}",
        wr.torque
    );
    let f =
        s.q.rotate(Vec3::new(0.0, 0.0, thrust)) - Vec3::new(0.0, 0.0, p.mass_kg * p.gravity_m_s2);
    assert!((wr.force - f).norm() <= 1e-12 * f.norm());
    // ω̇ = J⁻¹(τ − ω × Jω − c·ω).
    let j = Vec3::from_array(p.inertia_kg_m2);
    let rhs = tau - s.w.cross(j.mul_elem(s.w)) - s.w * p.angular_damping_n_m_s_rad;
    let wd = Vec3::new(rhs.x / j.x, rhs.y / j.y, rhs.z / j.z);
    let d = m.derivative(&s, &rpm, &[]);
    assert!((d.w_dot - wd).norm() <= 1e-12 * wd.norm());
}

#[test]
fn motor_lag_reaches_63_percent_of_a_step_in_t() {
    let p = cf2();
    for (integ, tol) in [
        (Integrator::Genesis, 1e-12),
        (Integrator::Euler, 1e-12),
        (Integrator::Rk4, 1e-7),
    ] {
        let sp = DynamicsSpec {
            motor_lag: true,
            ..spec(integ)
        };
        let m = Model::new(&p, &sp);
        let cmd = m.action_to_rpm([0.625; 4]); // 1.5 ω_hover
        let frac = |s: &State| (s.rpm[0] - p.hover_rpm) / (cmd[0] - p.hover_rpm);
        let s14 = run(&m, rest(), cmd, 14);
        let s15 = run(&m, rest(), cmd, 15); // T = 0.15 s = 15 control steps
        assert!(frac(&s14) < 0.63);
        assert!(
            (frac(&s15) - (1.0 - libm::exp(-1.0))).abs() < tol,
            "{integ:?}: {}",
            frac(&s15)
        );
        assert!(s15.rpm.iter().all(|r| *r == s15.rpm[0]));
    }
    // Lag off: the rotors follow the command at once.
    let m = Model::new(&p, &DynamicsSpec::default());
    let cmd = m.action_to_rpm([0.625; 4]);
    assert_eq!(run(&m, rest(), cmd, 1).rpm, cmd);
}

#[test]
fn wall_effect_raises_thrust_near_a_floor_or_ceiling_and_is_zero_when_off() {
    let p = cf2();
    let on = DynamicsSpec {
        wall_effect: true,
        ..DynamicsSpec::default()
    };
    let m_on = Model::new(&p, &on);
    let m_off = Model::new(&p, &DynamicsSpec::default());
    let mut s = rest();
    s.p = Vec3::new(0.0, 0.0, 0.1);
    let w = [p.hover_rpm; 4];
    let floor = WallPlane::new(Vec3::ZERO, Vec3::Z);
    let ceiling = WallPlane::new(Vec3::new(0.0, 0.0, 0.3), -Vec3::Z);
    let side = WallPlane::new(Vec3::new(-0.1, 0.0, 0.0), Vec3::X);
    let f0 = p.kf * w[0] * w[0];
    // gym-pybullet-drones: F = kf ω² GEC (R/(4h))², h = 0.1 m for every rotor when level.
    let ge = |h: f64| on.ground_effect_coeff * (on.prop_radius_m / (4.0 * h)).powi(2);
    let t_floor = m_on.wrench(&s, &w, &[floor]).thrust;
    assert!(
        t_floor
            .iter()
            .all(|t| rel(*t, f0 * (1.0 + ge(0.1))) < 1e-12),
        "{t_floor:?}"
    );
    let t_ceil = m_on.wrench(&s, &w, &[ceiling]).thrust;
    assert!(t_ceil.iter().all(|t| rel(*t, f0 * (1.0 + ge(0.2))) < 1e-12));
    assert_eq!(m_on.wrench(&s, &w, &[side]).thrust, [f0; 4]);
    // Clipped below at ground_effect_min_height_m.
    s.p.z = 0.001;
    let t_low = m_on.wrench(&s, &w, &[floor]).thrust;
    assert!(rel(t_low[0], f0 * (1.0 + ge(on.ground_effect_min_height_m))) < 1e-12);
    // A tilted drone: the rotors nearer the floor gain more, so it rights itself.
    s.p.z = 0.06;
    s.q = Quat::from_axis_angle(Vec3::X, 0.3); // left side (+y) up
    let wr = m_on.wrench(&s, &w, &[floor]);
    assert!(wr.thrust[0] > wr.thrust[3] && wr.torque.x < 0.0, "{wr:?}");
    // Off: walls are ignored, bit for bit.
    s.q = Quat::IDENTITY;
    assert_eq!(
        m_off.wrench(&s, &w, &[floor, ceiling]),
        m_off.wrench(&s, &w, &[])
    );
    let a = run(&m_off, s, w, 10);
    let mut b = s;
    for _ in 0..10 {
        b = m_off.step(b, w, &[floor, ceiling, side]);
    }
    assert_eq!(a, b);
    // On, stepping near the floor climbs faster than without it.
    let up = {
        let mut x = s;
        for _ in 0..10 {
            x = m_on.step(x, w, &[floor]);
        }
        x
    };
    assert!(up.p.z > a.p.z + 1e-4, "{} vs {}", up.p.z, a.p.z);
}

#[test]
fn drag_follows_gym_pybullet_drones() {
    let p = cf2();
    let sp = DynamicsSpec {
        drag: true,
        ..DynamicsSpec::default()
    };
    let m = Model::new(&p, &sp);
    let mut s = rest();
    s.v = Vec3::new(1.0, -2.0, 0.5);
    let w = [14000.0, 14500.0, 15000.0, 13000.0];
    let sum: f64 = w
        .iter()
        .map(|r| 2.0 * std::f64::consts::PI * r / 60.0)
        .sum();
    let c = Vec3::new(sp.drag_coeff[0], sp.drag_coeff[0], sp.drag_coeff[1]);
    let expect = -(c.mul_elem(s.v) * sum);
    let off = Model::new(&p, &DynamicsSpec::default()).wrench(&s, &w, &[]);
    let on = m.wrench(&s, &w, &[]);
    assert!(((on.force - off.force) - expect).norm() < 1e-12 * expect.norm());
    assert_eq!(on.torque, off.torque);
}

#[test]
fn action_map_is_eq_3_with_clipping() {
    let p = cf2();
    let sp = DynamicsSpec::default();
    let r = action_to_rpm([-1.0, 1.0, 3.0, f32::NAN], &p, &sp);
    assert!(rel(r[0], 0.2 * p.hover_rpm) < 1e-15 && rel(r[1], 1.8 * p.hover_rpm) < 1e-15);
    assert_eq!(r[2], r[1]);
    assert_eq!(r[3], p.hover_rpm);
    assert_eq!(
        Model::new(&p, &sp).action_to_rpm([-1.0, 1.0, 3.0, f32::NAN]),
        r
    );
}

#[test]
fn exp_map_series_and_libm_branches_agree() {
    for t in [0.0, 1e-9, 1e-4, 0.05, 0.0999, 0.1001, 0.5, 3.0] {
        let axis = Vec3::new(0.48, -0.6, 0.64);
        let q = exp_map(axis * t);
        let r = Quat::from_axis_angle(axis, t);
        let d = Vec3::new(q.w - r.w, q.x - r.x, q.y - r.y).norm() + (q.z - r.z).abs();
        assert!(d < 4e-16, "t = {t}: {q:?} vs {r:?}");
    }
    assert_eq!(exp_map(Vec3::ZERO), Quat::IDENTITY);
}

/// Genesis' hold: the rotor force is turned into the world frame once, at the attitude when the
/// rpm are set, so over one control step Δv = dt·(R₀·(0, 0, T)/m − g·ẑ) however fast the
/// body turns; `euler` re-evaluates the direction on each substep and lands elsewhere.
#[test]
fn genesis_holds_the_rotor_force_in_the_world_frame_over_the_step() {
    let p = cf2();
    let mut s0 = rest();
    s0.q = Quat::from_axis_angle(Vec3::new(0.3, -0.5, 0.8).normalize(), 0.7);
    s0.w = Vec3::new(4.0, -3.0, 1.5);
    let cmd = [12000.0, 15500.0, 17250.0, 13100.0];
    let thrust: f64 = cmd.iter().map(|r| p.kf * r * r).sum();
    let dt = DynamicsSpec::default().dt_s;
    let expect = (s0.q.body_z() * (thrust / p.mass_kg) - Vec3::Z * p.gravity_m_s2) * dt;
    let g = Model::new(&p, &spec(Integrator::Genesis)).step(s0, cmd, &[]);
    let e = Model::new(&p, &spec(Integrator::Euler)).step(s0, cmd, &[]);
    assert!(
        (g.v - s0.v - expect).norm() <= 1e-12 * expect.norm(),
        "{:?}",
        g.v
    );
    assert!((e.v - s0.v - expect).norm() > 1e-5, "{:?}", e.v);
}

/// Torque-free spin about a principal axis: the implicit damping scales the rate by
/// J/(J + c·h) per substep, and the midpoint rule turns the attitude by the trapezoid sum of
/// the rates, h·(ω_k + ω_{k+1})/2; over 3 s that is the continuous decay e^(−c·t/J) to
/// O(N·(c·h/J)²).
#[test]
fn genesis_damping_is_implicit_and_the_attitude_follows_the_midpoint_rate() {
    let mut p = cf2();
    p.gravity_m_s2 = 0.0;
    let c = p.angular_damping_n_m_s_rad;
    let jz = p.inertia_kg_m2[2];
    let m = Model::new(&p, &spec(Integrator::Genesis));
    let h = m.substep_s();
    let w0 = 12.0;
    let mut s = rest();
    s.w = Vec3::new(0.0, 0.0, w0);
    let n = 600; // 300 control steps of 2 substeps
    s = run(&m, s, [0.0; 4], n / 2);
    let k = jz / (jz + c * h);
    let w_n = w0 * k.powi(n as i32);
    assert!(rel(s.w.z, w_n) < 1e-12, "{} vs {w_n}", s.w.z);
    let cont = w0 * libm::exp(-c * 3.0 / jz);
    assert!(rel(s.w.z, cont) < 2e-6, "{} vs {cont}", s.w.z);
    // Yaw angle: Σ h·(ω_k + ω_{k+1})/2 = h·(w0 + w_n)/2 + h·Σ_{0<k<n} ω_k.
    let inner: f64 = (1..n).map(|i| w0 * k.powi(i as i32)).sum();
    let angle = h * (w0 + w_n) / 2.0 + h * inner;
    let expect = Quat::from_axis_angle(Vec3::Z, angle);
    let d = s.q.conj().mul(expect);
    assert!(
        Vec3::new(d.x, d.y, d.z).norm() < 1e-11,
        "{:?} vs {expect:?}",
        s.q
    );
    // Without damping the rate stays exactly constant.
    let mut s = rest();
    s.w = Vec3::new(0.0, 0.0, w0);
    let m0 = Model::new(&undamped(), &spec(Integrator::Genesis));
    assert_eq!(run(&m0, s, [p.hover_rpm; 4], 300).w, s.w);
}

#[test]
fn free_functions_equal_the_prebuilt_model() {
    let p = cf2();
    for sp in [
        DynamicsSpec::default(),
        DynamicsSpec {
            integrator: Integrator::Rk4,
            motor_lag: true,
            drag: true,
            wall_effect: true,
            ..DynamicsSpec::default()
        },
    ] {
        let m = Model::new(&p, &sp);
        let walls = [WallPlane::new(Vec3::new(0.0, 0.0, -0.2), Vec3::Z)];
        let mut a = rest();
        let mut b = rest();
        for k in 0..50 {
            let cmd = m.action_to_rpm([0.1 * (k % 3) as f32, -0.2, 0.3, 0.0]);
            a = m.step(a, cmd, &walls);
            b = step(b, cmd, &p, &sp, &walls);
        }
        assert_eq!(a, b);
    }
}

fn random_state() -> impl Strategy<Value = State> {
    (
        prop::array::uniform3(-1.0f64..1.0),
        prop::array::uniform3(-2.0f64..2.0),
        prop::array::uniform4(-1.0f64..1.0),
        prop::array::uniform3(-10.0f64..10.0),
    )
        .prop_filter("non-degenerate quaternion", |(_, _, q, _)| {
            q.iter().map(|x| x * x).sum::<f64>() > 0.01
        })
        .prop_map(|(p, v, q, w)| State {
            p: Vec3::from_array(p),
            v: Vec3::from_array(v),
            q: Quat::new(q[0], q[1], q[2], q[3]).normalize(),
            w: Vec3::from_array(w),
            rpm: [QuadrotorParams::crazyflie2().hover_rpm; 4],
        })
}

fn actions(n: usize) -> impl Strategy<Value = Vec<[f32; 4]>> {
    prop::collection::vec(prop::array::uniform4(-1.0f32..=1.0), 1..n)
}

fn all_effects(integrator: Integrator) -> DynamicsSpec {
    DynamicsSpec {
        integrator,
        motor_lag: true,
        drag: true,
        wall_effect: true,
        ..DynamicsSpec::default()
    }
}

/// Reflections of a state: `m = 0` mirrors y → −y (rotors 0↔3, 1↔2), `m = 1` mirrors x → −x
/// (rotors 0↔1, 2↔3). Positions and velocities reflect; the body rate (a pseudovector) and the
/// quaternion's vector part flip the other two components.
fn mirror(s: &State, m: usize) -> State {
    let (perm, sx, sy) = if m == 0 {
        ([3, 2, 1, 0], 1.0, -1.0)
    } else {
        ([1, 0, 3, 2], -1.0, 1.0)
    };
    State {
        p: Vec3::new(sx * s.p.x, sy * s.p.y, s.p.z),
        v: Vec3::new(sx * s.v.x, sy * s.v.y, s.v.z),
        q: Quat::new(s.q.w, sy * s.q.x, sx * s.q.y, -s.q.z),
        w: Vec3::new(sy * s.w.x, sx * s.w.y, -s.w.z),
        rpm: perm.map(|i| s.rpm[i]),
    }
}

fn close(a: &State, b: &State, tol: f64) -> bool {
    let d = (a.p - b.p).norm()
        + (a.v - b.v).norm()
        + (a.w - b.w).norm() * 1e-2
        + (a.q.w - b.q.w).abs()
        + (a.q.x - b.q.x).abs()
        + (a.q.y - b.q.y).abs()
        + (a.q.z - b.q.z).abs();
    let r: f64 = (0..4).map(|i| (a.rpm[i] - b.rpm[i]).abs()).sum();
    d < tol && r < tol * 1e4
}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: 64,
        // Fixed seed: CI runs the same cases every time (a failure reproduces exactly).
        rng_seed: proptest::test_runner::RngSeed::Fixed(0x6479_6e61),
        ..ProptestConfig::default()
    })]

    #[test]
    fn quaternion_stays_unit(s0 in random_state(), acts in actions(200), i in 0usize..3) {
        let integ = ALL[i];
        let m = Model::new(&QuadrotorParams::crazyflie2(), &spec(integ));
        let mut s = s0;
        for a in &acts {
            s = m.step(s, m.action_to_rpm(*a), &[]);
            prop_assert!((s.q.norm() - 1.0).abs() < 1e-14, "|q| = {}", s.q.norm());
        }
    }

    /// No gravity, rotors off: L = R·Jω (world) and E = ½ωᵀJω are conserved; an asymmetric
    /// inertia exercises the gyroscopic term.
    #[test]
    fn torque_free_rk4_conserves_angular_momentum_and_energy(s0 in random_state()) {
        let mut p = undamped();
        p.gravity_m_s2 = 0.0;
        p.inertia_kg_m2 = [1.4e-5, 1.9e-5, 2.5e-5];
        let sp = DynamicsSpec { dt_s: 1e-3, substeps: 1, ..spec(Integrator::Rk4) };
        let m = Model::new(&p, &sp);
        let j = Vec3::from_array(p.inertia_kg_m2);
        let l = |s: &State| s.q.rotate(j.mul_elem(s.w));
        let e = |s: &State| 0.5 * s.w.dot(j.mul_elem(s.w));
        let mut s = s0;
        for _ in 0..1000 {
            s = m.step(s, [0.0; 4], &[]);
        }
        let (l0, l1) = (l(&s0), l(&s));
        prop_assert!((l1 - l0).norm() <= 1e-9 * l0.norm() + 1e-18, "L {:?} -> {:?}", l0, l1);
        prop_assert!((e(&s) - e(&s0)).abs() <= 1e-9 * e(&s0) + 1e-18);
        prop_assert!((s.p - (s0.p + s0.v * 1.0)).norm() < 1e-12);
    }

    #[test]
    fn x_configuration_is_mirror_symmetric(
        s0 in random_state(), acts in actions(100), m_axis in 0usize..2, i in 0usize..3,
    ) {
        let integ = ALL[i];
        let sp = DynamicsSpec { motor_lag: true, drag: true, ..spec(integ) };
        let m = Model::new(&QuadrotorParams::crazyflie2(), &sp);
        let perm = if m_axis == 0 { [3, 2, 1, 0] } else { [1, 0, 3, 2] };
        let mut a = s0;
        let mut b = mirror(&s0, m_axis);
        for act in &acts {
            a = m.step(a, m.action_to_rpm(*act), &[]);
            b = m.step(b, m.action_to_rpm(perm.map(|i| act[i])), &[]);
        }
        let ma = mirror(&a, m_axis);
        prop_assert!(close(&ma, &b, 1e-9), "{:?}\nvs\n{:?}", ma, b);
    }

    #[test]
    fn state_stays_finite_for_any_action_sequence(acts in actions(500), i in 0usize..3) {
        let integ = ALL[i];
        for sp in [spec(integ), all_effects(integ)] {
            let m = Model::new(&QuadrotorParams::crazyflie2(), &sp);
            let walls = [
                WallPlane::new(Vec3::new(0.0, 0.0, -0.25), Vec3::Z),
                WallPlane::new(Vec3::new(0.0, 0.0, 0.25), -Vec3::Z),
                WallPlane::new(Vec3::new(0.0, -0.25, 0.0), Vec3::Y),
                WallPlane::new(Vec3::new(0.0, 0.25, 0.0), -Vec3::Y),
            ];
            let mut s = rest();
            for a in &acts {
                s = m.step(s, m.action_to_rpm(*a), &walls);
                prop_assert!(s.is_finite(), "{:?}", s);
            }
        }
    }
}
