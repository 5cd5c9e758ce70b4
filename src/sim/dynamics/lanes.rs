//! The four-lane step ([`Model::step4`]): four vehicle states at once, lane `k` bit for bit
//! the scalar [`Model::step`] of lane `k` (the same operations in the same order; the midpoint
//! solve is the scalar one, generic over the lane type).

use super::{midpoint_rate, Integrator, Model, State};
use crate::base::lanes::{F4, LANES, M4, Q4, V3};

/// Four vehicle states, one per lane ([`Model::step4`]). The rotor speeds are not carried: the
/// lane step takes them as its input ([`Model::rotor_speeds`]).
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct State4 {
    pub p: V3,
    pub v: V3,
    pub q: Q4,
    pub w: V3,
}

impl State4 {
    /// Per lane: p, v, q and ω all finite (the [`State::is_finite`] of those fields).
    #[inline(always)]
    pub fn finite(&self) -> M4 {
        let inf = F4::splat(f64::INFINITY);
        // |x| < ∞ is false for ±∞ and NaN.
        let fin = |x: F4| x.abs().lt(inf);
        let v3 = |v: &V3| fin(v.x).and(fin(v.y)).and(fin(v.z));
        v3(&self.p)
            .and(v3(&self.v))
            .and(
                fin(self.q.w)
                    .and(fin(self.q.x))
                    .and(fin(self.q.y))
                    .and(fin(self.q.z)),
            )
            .and(v3(&self.w))
    }
    /// From four states.
    #[inline(always)]
    pub fn gather(s: [&State; LANES]) -> State4 {
        State4 {
            p: V3::gather(s.map(|x| x.p)),
            v: V3::gather(s.map(|x| x.v)),
            q: Q4::gather(s.map(|x| x.q)),
            w: V3::gather(s.map(|x| x.w)),
        }
    }
    /// Lane `k` as a state with rotor speeds `rpm`.
    #[inline(always)]
    pub fn lane(&self, k: usize, rpm: [f64; 4]) -> State {
        State {
            p: self.p.lane(k),
            v: self.v.lane(k),
            q: self.q.lane(k),
            w: self.w.lane(k),
            rpm,
        }
    }
}

/// What one lane of [`Model::step4`] and its rotor speeds read of a model that a
/// domain-randomised episode changes (mass, inertia, kf, km, the motor lag), in 64 bytes (one
/// cache line per env, not the model's seven); [`Params4::gather`] forms the step's terms from
/// them with the model's own operations. [`Model::lane_model`] makes it.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub(crate) struct LaneModel {
    kf: f64,
    /// The yaw moment per rotor is `km · spin_i` (the model's own product, formed per step).
    km: f64,
    mass: f64,
    inertia: [f64; 3],
    lag_alpha_step: f64,
    motor_lag: bool,
}

impl LaneModel {
    /// [`Model::rotor_speeds`] of the model it was made from: the same bits.
    #[inline(always)]
    pub fn rotor_speeds(&self, rpm: &[f64; 4], cmd: &[f64; 4]) -> [f64; 4] {
        if self.motor_lag {
            [0, 1, 2, 3].map(|i| cmd[i] + (rpm[i] - cmd[i]) * self.lag_alpha_step)
        } else {
            *cmd
        }
    }
}

/// The per-lane parameters of [`Model::step4`]: what a domain-randomised episode changes
/// (mass, inertia, kf, km), one lane per model. [`splat`](Self::splat) of one model gives every
/// lane its values.
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct Params4 {
    kf: F4,
    yaw: [F4; 4],
    weight: F4,
    inv_mass: F4,
    mid_a: [F4; 3],
    gyro_d: [F4; 3],
}

impl Params4 {
    /// Lane `k` from `m[k]`; what no draw changes (the substep, the angular damping, gravity,
    /// the rotors' spin directions) from `base`. Each term is formed with [`Model::new`]'s
    /// operations, so lane `k` holds the bits of `Model::new` of lane `k`'s parameters.
    #[inline(always)]
    pub fn gather(m: [&LaneModel; LANES], base: &Model) -> Params4 {
        #[inline(always)]
        fn lanes(m: &[&LaneModel; LANES], f: impl Fn(&LaneModel) -> f64) -> F4 {
            F4::from_fn(|k| f(m[k]))
        }
        let sp = F4::splat;
        let (mass, km) = (lanes(&m, |x| x.mass), lanes(&m, |x| x.km));
        let j = [0, 1, 2].map(|i| lanes(&m, |x| x.inertia[i]));
        let (h, c) = (base.h, base.damping);
        // `2.0 / h * (inertia + c * h)` and `inertia.z - inertia.y` etc., as in `Model::new`.
        let (two_h, ch) = (sp(2.0 / h), sp(c * h));
        Params4 {
            kf: lanes(&m, |x| x.kf),
            yaw: [0, 1, 2, 3].map(|i| km * sp(base.spin[i])),
            weight: mass * sp(base.g),
            inv_mass: sp(1.0) / mass,
            mid_a: j.map(|x| two_h * (x + ch)),
            gyro_d: [j[2] - j[1], j[0] - j[2], j[1] - j[0]],
        }
    }
    /// Every lane from `m`.
    pub fn splat(m: &Model) -> Params4 {
        Params4::gather([&m.lane_model(); LANES], m)
    }
}

impl Model {
    /// The values one lane of [`step4`](Self::step4) and [`rotor_speeds`](Self::rotor_speeds)
    /// read, in one block.
    pub(crate) fn lane_model(&self) -> LaneModel {
        LaneModel {
            kf: self.kf,
            km: self.km,
            mass: self.mass,
            inertia: self.inertia.to_array(),
            lag_alpha_step: self.lag_alpha_step,
            motor_lag: self.motor_lag,
        }
    }

    /// [`action_to_rpm`](Self::action_to_rpm) of one value already clipped to [−1, 1] (not
    /// NaN): the same bits.
    #[inline(always)]
    pub(crate) fn rpm_of_clipped(&self, x: f32) -> f64 {
        self.hover_rpm + self.gain_rpm * x as f64
    }

    /// Whether [`step4`](Self::step4) applies to this model: the `genesis` integrator with the
    /// wall effect off (the default; motor lag on or off).
    pub(crate) fn lanes_apply(&self) -> bool {
        self.integrator == Integrator::Genesis && !self.wall_effect
    }

    /// The rotor speeds the `genesis` step's wrench uses for command `cmd` (rpm) from rotor
    /// speeds `rpm` at the step's start: after the motor lag over the whole step when on, else
    /// the command.
    #[inline(always)]
    pub(crate) fn rotor_speeds(&self, rpm: &[f64; 4], cmd: &[f64; 4]) -> [f64; 4] {
        if self.motor_lag {
            [0, 1, 2, 3].map(|i| cmd[i] + (rpm[i] - cmd[i]) * self.lag_alpha_step)
        } else {
            *cmd
        }
    }

    /// [`step`](Self::step) of four states at once, lane `k` with the parameters of lane `k`
    /// of `p` and rotor speeds `rotor[k]` ([`rotor_speeds`](Self::rotor_speeds) of its model),
    /// no walls: lane `k` of the result equals `step(lane k, cmd[k], &[])` of lane `k`'s model
    /// bit for bit (the operations of [`wrench`](Self::wrench) and `step_genesis` in the same
    /// order). `self` gives what no lane changes (substeps, rotor positions, damping, drag).
    /// Only where [`lanes_apply`](Self::lanes_apply).
    #[inline(always)]
    pub(crate) fn step4(&self, p: &Params4, s: &mut State4, rotor: &[[f64; 4]; LANES]) {
        debug_assert!(self.lanes_apply());
        let c = |i: usize| F4::from_fn(|k| rotor[k][i]);
        let (c0, c1, c2, c3) = (c(0), c(1), c(2), c(3));
        let kf = p.kf;
        let f = [kf * c0 * c0, kf * c1 * c1, kf * c2 * c2, kf * c3 * c3];
        let thrust = f[0] + f[1] + f[2] + f[3];
        let r = &self.rotor;
        let sp = F4::splat;
        let mut torque = V3 {
            x: sp(r[0].y) * f[0] + sp(r[1].y) * f[1] + sp(r[2].y) * f[2] + sp(r[3].y) * f[3],
            y: -(sp(r[0].x) * f[0] + sp(r[1].x) * f[1] + sp(r[2].x) * f[2] + sp(r[3].x) * f[3]),
            z: p.yaw[0] * c0 * c0 + p.yaw[1] * c1 * c1 + p.yaw[2] * c2 * c2 + p.yaw[3] * c3 * c3,
        };
        let mut force = s.q.body_z().scale(thrust);
        force.z = force.z - p.weight;
        if self.drag {
            let drag_sum = c0 + c1 + c2 + c3;
            force = force - s.v.mul_elem(self.drag_k).scale(drag_sum);
        }
        let h = self.h;
        let dv = force.scale(p.inv_mass * h);
        let c = sp(self.damping);
        for k in 0..self.substeps {
            // genesis_update
            let [x, y, z] = midpoint_rate(
                p.mid_a,
                p.gyro_d,
                c,
                self.newton,
                [s.w.x, s.w.y, s.w.z],
                [torque.x, torque.y, torque.z],
            );
            let wm = V3 { x, y, z };
            s.v = s.v + dv;
            s.p = s.p + s.v * h;
            let dq = exp_map4(wm * h);
            s.q = s.q.mul(dq).normalize();
            s.w = wm * 2.0 - s.w;
            if k + 1 < self.substeps {
                torque = dq.inverse_rotate(torque);
            }
        }
    }
}

/// [`exp_map`] per lane: the series for every lane, `libm::sincos` for the lanes off it.
#[inline(always)]
fn exp_map4(theta: V3) -> Q4 {
    let t2 = theta.norm2();
    let x = F4::splat(0.25) * t2;
    let sp = F4::splat;
    let one = sp(1.0);
    let mut c = one
        + x * (sp(-0.5) + x * (sp(1.0 / 24.0) + x * (sp(-1.0 / 720.0) + x * sp(1.0 / 40320.0))));
    let mut s = sp(0.5)
        * (one
            + x * (sp(-1.0 / 6.0)
                + x * (sp(1.0 / 120.0) + x * (sp(-1.0 / 5040.0) + x * sp(1.0 / 362880.0)))));
    let series = t2.lt(sp(0.01));
    if !series.all() {
        for k in 0..LANES {
            if !series.get(k) {
                let t = t2.0[k].sqrt();
                let (sn, cs) = libm::sincos(0.5 * t);
                c.0[k] = cs;
                s.0[k] = sn / t;
            }
        }
    }
    Q4 {
        w: c,
        x: theta.x * s,
        y: theta.y * s,
        z: theta.z * s,
    }
}
