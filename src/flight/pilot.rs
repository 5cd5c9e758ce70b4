//! The scripted pilot: a hand-written geometric controller flying through the same action
//! interface as the learners. It follows a carrot point `lookahead_m` ahead on the centerline,
//! slows before sharp joints, and tracks the commanded acceleration with a geometric attitude
//! controller (Lee et al. 2010) and the X-configuration mixer. It reads the privileged state
//! (position, duct), not the observation: it is a reference and a test oracle, not a baseline
//! learner.

use crate::base::math::Vec3;
use crate::flight::{DuctFlight, FlightState, ACT_DIM};

/// Gains and limits of the pilot (defaults tuned on the default duct spec).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PilotGains {
    /// Carrot distance ahead of the closest centerline point, m.
    pub lookahead_m: f64,
    /// Cruise speed on straight parts, m/s.
    pub cruise_m_s: f64,
    /// Speed at a 90° joint, m/s (interpolated by the turn angle).
    pub corner_m_s: f64,
    /// Distance before a joint where braking starts, m.
    pub brake_m: f64,
    /// Lateral gain toward the centerline, 1/s.
    pub k_lat: f64,
    /// Velocity tracking gain, 1/s.
    pub k_vel: f64,
    /// Acceleration limit, m/s².
    pub max_acc: f64,
    /// Tilt limit, rad.
    pub max_tilt: f64,
    /// Attitude natural frequency (roll, pitch), rad/s.
    pub wn_rp: f64,
    /// Attitude natural frequency (yaw), rad/s.
    pub wn_yaw: f64,
}

impl Default for PilotGains {
    fn default() -> Self {
        PilotGains {
            lookahead_m: 0.3,
            cruise_m_s: 1.4,
            corner_m_s: 0.5,
            brake_m: 0.6,
            k_lat: 3.0,
            k_vel: 4.0,
            max_acc: 6.0,
            max_tilt: 0.6,
            wn_rp: 30.0,
            wn_yaw: 8.0,
        }
    }
}

/// The scripted pilot for one airframe.
#[derive(Clone, Debug)]
pub struct Pilot {
    gains: PilotGains,
    mass: f64,
    g: f64,
    inertia: Vec3,
    /// Rows: rotor i's thrust from [T, τx, τy, τz].
    mix: [[f64; 4]; 4],
    kf: f64,
    hover_rpm: f64,
    gain: f64,
}

impl Pilot {
    /// The pilot for `env`'s vehicle with default gains.
    pub fn new(env: &DuctFlight) -> Pilot {
        Pilot::with_gains(env, PilotGains::default())
    }

    /// The pilot with explicit gains.
    pub fn with_gains(env: &DuctFlight, gains: PilotGains) -> Pilot {
        let v = &env.spec().vehicle;
        let ratio = v.km / v.kf;
        // Allocation: [T, τx, τy, τz] = A f, τ = r × (0, 0, f) + (km/kf)·spin·f.
        let mut a = [[0.0; 4]; 4];
        for (i, r) in v.rotor_positions_m.iter().enumerate() {
            a[0][i] = 1.0;
            a[1][i] = r[1];
            a[2][i] = -r[0];
            a[3][i] = ratio * v.spin[i];
        }
        Pilot {
            gains,
            mass: v.mass_kg,
            g: v.gravity_m_s2,
            inertia: Vec3::from_array(v.inertia_kg_m2),
            mix: invert4(a),
            kf: v.kf,
            hover_rpm: v.hover_rpm,
            gain: env.spec().dynamics.action_gain,
        }
    }

    /// The action for state `s` of `env`.
    pub fn act(&self, env: &DuctFlight, s: &FlightState) -> [f32; ACT_DIM] {
        let k = &self.gains;
        let duct = env.duct(s);
        let d = &s.dynamics;
        let c = duct.closest_centerline(d.p);
        let (_, si) = duct.centerline_point(c.arc_m + k.lookahead_m);
        let segs = duct.segments();
        let tangent = segs[si].dir;
        // Speed: brake before the next joint according to its turn angle.
        let cur = &segs[c.segment];
        let to_joint = cur.arc_start_m + cur.length_m - c.arc_m;
        let mut speed = k.cruise_m_s;
        if c.segment + 1 < segs.len() {
            let turn = segs[c.segment + 1].turn_rad.abs() / core::f64::consts::FRAC_PI_2;
            let corner = k.cruise_m_s + (k.corner_m_s - k.cruise_m_s) * turn.min(1.0);
            let x = (to_joint / k.brake_m).clamp(0.0, 1.0);
            speed = corner + (k.cruise_m_s - corner) * x;
        }
        let lateral = c.point - d.p;
        let v_des = tangent * speed + lateral * k.k_lat;
        let mut acc = (v_des - d.v) * k.k_vel;
        let an = acc.norm();
        if an > k.max_acc {
            acc = acc * (k.max_acc / an);
        }
        let mut f = (acc + Vec3::Z * self.g) * self.mass;
        // Tilt limit.
        let fh = Vec3::new(f.x, f.y, 0.0);
        let max_h = f.z.max(0.0) * libm::tan(k.max_tilt);
        let fhn = fh.norm();
        if fhn > max_h && fhn > 0.0 {
            let s = max_h / fhn;
            f = Vec3::new(f.x * s, f.y * s, f.z);
        }
        let z_des = f.normalize();
        let yaw = libm::atan2(tangent.y, tangent.x);
        let x_c = Vec3::new(libm::cos(yaw), libm::sin(yaw), 0.0);
        let y_des = z_des.cross(x_c).normalize();
        let x_des = y_des.cross(z_des);
        let (bx, by, bz) = (d.q.body_x(), d.q.rotate(Vec3::Y), d.q.body_z());
        // e_R = ½ vee(R_dᵀR − RᵀR_d), with R = [bx by bz], R_d = [x_des y_des z_des].
        let rd = [x_des, y_des, z_des];
        let r = [bx, by, bz];
        let m = |i: usize, j: usize| rd[i].dot(r[j]) - r[i].dot(rd[j]);
        let e_r = Vec3::new(m(2, 1), m(0, 2), m(1, 0)) * 0.5;
        let (wrp, wy) = (k.wn_rp, k.wn_yaw);
        let kp = Vec3::new(wrp * wrp, wrp * wrp, wy * wy);
        let kd = Vec3::new(2.0 * 0.8 * wrp, 2.0 * 0.8 * wrp, 2.0 * 0.8 * wy);
        let j = self.inertia;
        let torque = -(e_r.mul_elem(kp).mul_elem(j)) - d.w.mul_elem(kd).mul_elem(j)
            + d.w.cross(d.w.mul_elem(j));
        let thrust = f.dot(bz).max(0.0);
        let u = [thrust, torque.x, torque.y, torque.z];
        let mut out = [0.0f32; ACT_DIM];
        for (i, o) in out.iter_mut().enumerate() {
            let fi = (0..4).map(|c| self.mix[i][c] * u[c]).sum::<f64>().max(0.0);
            let rpm = (fi / self.kf).sqrt();
            *o = ((rpm / self.hover_rpm - 1.0) / self.gain).clamp(-1.0, 1.0) as f32;
        }
        out
    }
}

/// Inverse of a 4×4 matrix by Gauss–Jordan elimination with partial pivoting.
///
/// # Panics
/// If the matrix is singular (an airframe whose rotors cannot produce independent
/// thrust, roll, pitch and yaw).
fn invert4(mut a: [[f64; 4]; 4]) -> [[f64; 4]; 4] {
    let mut inv = [[0.0; 4]; 4];
    for (i, row) in inv.iter_mut().enumerate() {
        row[i] = 1.0;
    }
    for col in 0..4 {
        let piv = (col..4)
            .max_by(|&x, &y| a[x][col].abs().total_cmp(&a[y][col].abs()))
            .unwrap();
        assert!(
            a[piv][col].abs() > 1e-15,
            "rotor allocation matrix is singular"
        );
        a.swap(col, piv);
        inv.swap(col, piv);
        let p = 1.0 / a[col][col];
        for c in 0..4 {
            a[col][c] *= p;
            inv[col][c] *= p;
        }
        for r in 0..4 {
            if r != col {
                let f = a[r][col];
                for c in 0..4 {
                    a[r][c] -= f * a[col][c];
                    inv[r][c] -= f * inv[col][c];
                }
            }
        }
    }
    inv
}
