//! The duct-flight MDP (paper §III-A, Table I): duct + dynamics + reward + termination.
//!
//! Step order: clip the action, map it to rotor speeds (paper Eq. 3), integrate the dynamics
//! one control step, then evaluate against the *current* target waypoint: collision and
//! violations, the nine reward terms, the waypoint pass (which advances the target), finish and
//! the time limit. The observation of a state carries the action executed in the step that led
//! to it (zeros after reset).
//!
//! Observation (20 values, f32): `p_rel` (3, world frame, target − position, × `pos_obs_scale`,
//! clipped to ±1), `p̂_rel^B` (3, unit vector to the target in the body frame), `q` (4, w first,
//! rotating body vectors into the world frame), `v^B` (3, body-frame velocity × `vel_obs_scale`,
//! clipped), `ω^B` (3, body rates × `ang_obs_scale`, clipped), `a_{t−1}` (4).

pub mod curriculum;
mod failure;
mod lanes;
mod noise;
pub mod obs;
pub mod pilot;
pub mod randomize;
pub mod spec;

pub use spec::{FlightSpec, NUM_TERMS, TERM_NAMES};

use crate::base::lanes::{F4, LANES, V3};
use crate::base::math::{Quat, Vec3};
use crate::base::seed::Component;
use crate::env::{Env, EpisodeKey, Step};
use crate::flight::randomize::{EpisodeDraw, RandomizeSpec};
use crate::flight::spec::{Heading, HEADING_MIN_SPEED_M_S};
use crate::sim::collision::CollisionMode;
use crate::sim::collision::DroneShape;
use crate::sim::duct::DuctSpec;
use crate::sim::duct::{Duct, Probe};
use crate::sim::dynamics::{LaneModel, Model, Params4, State as DynState, State4, WallPlane};
use serde::{Deserialize, Serialize};
use std::sync::{Arc, OnceLock};

pub(crate) use failure::duct_failure;
pub use failure::{catch_duct_failure, quiet_duct_failures, DuctFailure};
pub use obs::OBS_DIM;
/// Action length (one per rotor).
pub const ACT_DIM: usize = 4;
/// Why an episode ended (or what happened this step).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum Event {
    /// Nothing notable.
    #[default]
    None,
    /// A waypoint was passed (episode goes on).
    Waypoint,
    /// The last waypoint was passed: success (terminated).
    Finish,
    /// The drone touched a wall (terminated).
    Collision,
    /// A violation of the flight envelope (terminated, with the crash penalty).
    Violation(Violation),
    /// Time limit (truncated).
    Timeout,
}

/// Which violation ended an episode.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Violation {
    /// A non-finite state.
    NonFinite,
    /// Tilt beyond `env.max_tilt_deg`.
    Tilt,
    /// Left the duct through its entrance.
    Entrance,
    /// The no-progress violation (`env.no_progress_window_s`).
    Stall,
}

impl Event {
    /// The CSV spelling: empty, `waypoint`, `finish`, `collision`, `violation:nonfinite`,
    /// `violation:tilt`, `violation:entrance`, `violation:stall`, `timeout`.
    pub fn as_str(self) -> &'static str {
        match self {
            Event::None => "",
            Event::Waypoint => "waypoint",
            Event::Finish => "finish",
            Event::Collision => "collision",
            Event::Violation(Violation::NonFinite) => "violation:nonfinite",
            Event::Violation(Violation::Tilt) => "violation:tilt",
            Event::Violation(Violation::Entrance) => "violation:entrance",
            Event::Violation(Violation::Stall) => "violation:stall",
            Event::Timeout => "timeout",
        }
    }
}

/// Weighted reward terms of one step (w_k · r_k, same order as [`TERM_NAMES`]).
pub type Terms = [f64; NUM_TERMS];

/// The per-episode duct, generated on first use from the state's key (so a deserialised
/// state regenerates it) and shared by cheap `Arc` clones.
#[derive(Clone, Debug, Default)]
pub struct DuctCell {
    duct: OnceLock<Arc<Duct>>,
    /// Address and length in bytes of the duct's step-query data, so a batch can prefetch it
    /// without first loading the duct (0: unknown, e.g. a deserialised state). A hint only.
    hint: (usize, usize),
}

/// The per-episode domain-randomisation draw, made on first use from the state's key (so a
/// deserialised state makes it again) and shared by cheap `Arc` clones. Empty while the spec's
/// `[randomize]` is off and for evaluation episodes.
#[derive(Clone, Debug, Default)]
pub struct DrawCell(OnceLock<Arc<EpisodeDraw>>);

impl DrawCell {
    /// A cell holding `x`: in `old`'s allocation when no one else holds it (a reset then
    /// allocates nothing), else in a new one.
    fn holding(mut old: DrawCell, x: EpisodeDraw) -> DrawCell {
        if let Some(d) = old.0.get_mut().and_then(Arc::get_mut) {
            *d = x;
            return old;
        }
        let cell = DrawCell::default();
        let _ = cell.0.set(Arc::new(x));
        cell
    }
}

/// The state of one duct-flight episode.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct FlightState {
    /// The episode's randomness address (its duct comes from it).
    pub key: EpisodeKey,
    /// The vehicle.
    pub dynamics: DynState,
    /// Index of the target waypoint (= number passed).
    pub target: u32,
    /// Control steps taken.
    pub steps: u32,
    /// The action executed in the last step (zeros after reset).
    pub prev_action: [f32; ACT_DIM],
    /// Arc positions along the centerline (m) of the last `W` steps, entry `k % W` holding
    /// step `k`'s, for the no-progress violation (`W` its window in steps; empty when it is
    /// off). Filled with the start's arc position at reset.
    pub arc_ring: Vec<f64>,
    #[serde(skip)]
    duct: DuctCell,
    #[serde(skip)]
    draw: DrawCell,
}

/// What a step's conclusion reads of the state before the step.
#[derive(Clone, Copy)]
struct Before {
    target: u32,
    steps: u32,
    prev_action: [f32; ACT_DIM],
    /// The arc position one window before the step's end (NaN when the check is off).
    past_arc: f64,
}

impl FlightState {
    #[inline(always)]
    fn before(&self) -> Before {
        let w = self.arc_ring.len();
        Before {
            target: self.target,
            steps: self.steps,
            prev_action: self.prev_action,
            past_arc: if w == 0 {
                f64::NAN
            } else {
                self.arc_ring[(self.steps as usize + 1) % w]
            },
        }
    }

    /// Takes one step's result: the new vehicle state, target, executed action and arc
    /// position.
    #[inline(always)]
    fn apply(&mut self, dynamics: DynState, target: u32, prev_action: [f32; ACT_DIM], arc: f64) {
        self.dynamics = dynamics;
        self.target = target;
        self.steps += 1;
        self.prev_action = prev_action;
        self.record_arc(arc);
    }

    /// Writes the arc position of the step just taken into the ring.
    #[inline(always)]
    fn record_arc(&mut self, arc: f64) {
        let w = self.arc_ring.len();
        if w != 0 {
            self.arc_ring[self.steps as usize % w] = arc;
        }
    }

    /// Waypoints passed so far.
    pub fn waypoints_passed(&self) -> u32 {
        self.target
    }
}

/// Everything one step reports beyond [`Step`].
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct StepInfo {
    /// The generic step result.
    pub step: Step,
    /// Weighted reward terms; they sum to `step.reward` (summed in term order).
    pub terms: Terms,
    /// What happened.
    pub event: Event,
    /// Distance from the closest centerline point after the step, m.
    pub deviation_m: f64,
}

/// The duct-flight environment of a spec. Immutable; `Sync`.
#[derive(Clone, Debug)]
pub struct DuctFlight {
    spec: FlightSpec,
    model: Model,
    shape: DroneShape,
    weights: [f64; NUM_TERMS],
    wp_radius2: f64,
    cos_max_tilt: f64,
    inv_side: f64,
    dt: f64,
    /// `shape.bounding_radius()` (the sphere test's radius), m.
    bounding_radius: f64,
    /// The spec's ducts are planar: a step reads fewer lines of a probe block (a planar duct
    /// derives its cross-section axes).
    planar: bool,
    /// The no-progress window, control steps (0: off).
    np_window: u32,
    /// The no-progress check starts after this many steps.
    np_grace: u32,
    /// d_h along the horizontal velocity (else toward the waypoint).
    heading_velocity: bool,
    /// `[perturb] action_latency_steps` = 1: the rotors run the previous action.
    latency: bool,
    /// `[perturb] observation_noise_std` per observation value (None: off).
    obs_noise: Option<[f64; OBS_DIM]>,
    /// The lane step's parameters of the spec's model (every lane).
    params4: Params4,
    /// The lane step's values of the spec's model.
    lane_model: LaneModel,
    /// `[randomize]` when on.
    randomize: Option<RandomizeSpec>,
    /// The duct spec per curriculum level (entry 0: the full task, `[duct]`).
    level_ducts: Vec<DuctSpec>,
}

impl DuctFlight {
    /// The env of a validated spec.
    pub fn new(spec: &FlightSpec) -> Self {
        DuctFlight {
            spec: spec.clone(),
            model: Model::new(&spec.vehicle, &spec.dynamics),
            shape: DroneShape {
                radius_m: spec.vehicle.collision_radius_m,
                length_m: spec.vehicle.collision_length_m,
            },
            weights: spec.reward.as_array(),
            wp_radius2: (spec.env.waypoint_radius_factor * spec.duct.side_m).powi(2),
            cos_max_tilt: libm::cos(spec.env.max_tilt_deg.to_radians()),
            inv_side: 1.0 / spec.duct.side_m,
            dt: spec.dynamics.dt_s,
            bounding_radius: DroneShape {
                radius_m: spec.vehicle.collision_radius_m,
                length_m: spec.vehicle.collision_length_m,
            }
            .bounding_radius(),
            planar: spec.duct.axis == crate::sim::duct::TurnAxis::Plane,
            np_window: spec.env.no_progress_window_steps(spec.dynamics.dt_s),
            np_grace: (spec.env.no_progress_grace_s / spec.dynamics.dt_s).round() as u32,
            heading_velocity: spec.env.heading == Heading::Velocity,
            latency: spec.perturb.action_latency_steps > 0,
            obs_noise: obs::per_obs_value(&spec.perturb.observation_noise_std),
            params4: Params4::splat(&Model::new(&spec.vehicle, &spec.dynamics)),
            lane_model: Model::new(&spec.vehicle, &spec.dynamics).lane_model(),
            randomize: spec.randomize.on.then(|| spec.randomize.clone()),
            level_ducts: if spec.curriculum.on {
                (0..=spec.curriculum.levels)
                    .map(|l| spec.curriculum.duct_at(l, &spec.duct))
                    .collect()
            } else {
                vec![spec.duct.clone()]
            },
        }
    }

    /// The domain-randomisation draw of `s`'s episode (None: `[randomize]` off, or an
    /// evaluation episode).
    #[inline(always)]
    pub fn draw<'a>(&self, s: &'a FlightState) -> Option<&'a EpisodeDraw> {
        let r = self.randomize.as_ref()?;
        if s.key.eval {
            return None;
        }
        Some(s.draw.0.get_or_init(|| {
            let d = r.draw(&s.key, &self.spec.vehicle, &self.spec.dynamics);
            Arc::new(d.expect("a training key of a spec with [randomize] on draws"))
        }))
    }

    /// The values `s`'s episode drew ([`RandomizeSpec::params`] of its key); None where it is
    /// not randomised (`[randomize]` off, or an evaluation episode).
    pub fn episode_params(
        &self,
        s: &FlightState,
    ) -> Option<crate::flight::randomize::EpisodeParams> {
        self.randomize.as_ref()?.params(&s.key)
    }

    /// The dynamics model of `s`'s episode (its draw's, else the spec's).
    #[inline(always)]
    fn model_of<'a>(&'a self, s: &'a FlightState) -> &'a Model {
        self.draw(s).map_or(&self.model, |d| &d.model)
    }

    /// Whether `s`'s episode runs with one step of action latency.
    #[inline(always)]
    fn latency_of(&self, s: &FlightState) -> bool {
        self.draw(s).map_or(self.latency, |d| d.latency)
    }

    /// The duct spec of curriculum level `level` (0: the full task).
    ///
    /// # Panics
    /// If `level` is beyond the spec's curriculum (`check_state` refuses such a state).
    pub fn duct_spec_at(&self, level: u32) -> &DuctSpec {
        &self.level_ducts[level as usize]
    }

    /// Whether the four-lane step applies (the dynamics allow it; a randomised draw changes
    /// neither the integrator nor the wall effect).
    #[inline(always)]
    fn lanes_step(&self) -> bool {
        self.model.lanes_apply()
    }

    /// The spec.
    pub fn spec(&self) -> &FlightSpec {
        &self.spec
    }

    /// The dynamics model.
    pub fn model(&self) -> &Model {
        &self.model
    }

    /// The duct of the episode addressed by `key` (training: `Component::DuctGen`, evaluation:
    /// `Component::EvalDuct`, at (env, episode)).
    ///
    /// # Panics
    /// If no duct can be drawn (the spec's generation limits are exhausted), with a
    /// [`DuctFailure`] payload that [`catch_duct_failure`] turns into an error.
    pub fn duct_for(&self, key: &EpisodeKey) -> Duct {
        let mut rng = key.stream(Component::DuctGen, Component::EvalDuct);
        Duct::generate(self.duct_spec_at(key.level), &mut rng)
            .unwrap_or_else(|e| duct_failure(key, e))
    }

    /// The duct of state `s`.
    #[inline]
    pub fn duct<'a>(&self, s: &'a FlightState) -> &'a Arc<Duct> {
        s.duct.duct.get_or_init(|| Arc::new(self.duct_for(&s.key)))
    }

    /// The start state in duct `duct` for `key`: on the centerline `start_offset_m` into
    /// segment 1, facing along it, level, rotors at hover, moving along it at
    /// `start_speed_m_s` (default at rest).
    pub fn start_state(&self, key: EpisodeKey, duct: Arc<Duct>) -> FlightState {
        let cell = DuctCell::default();
        let _ = cell.duct.set(duct);
        self.start_in(key, cell, Vec::new(), DrawCell::default())
    }

    /// [`start_state`](Self::start_state) in the duct `cell` already holds, reusing `ring`'s
    /// allocation for the arc ring and `old`'s for a randomised draw.
    fn start_in(
        &self,
        key: EpisodeKey,
        mut cell: DuctCell,
        mut ring: Vec<f64>,
        old: DrawCell,
    ) -> FlightState {
        let duct = cell.duct.get().expect("the cell holds the episode's duct");
        let s0 = duct.segment(0);
        let p = s0.start + s0.dir * self.spec.env.start_offset_m.min(s0.length_m);
        let yaw = libm::atan2(s0.dir.y, s0.dir.x);
        let mut d = DynState::at_rest(p, &self.spec.vehicle);
        d.q = Quat::from_axis_angle(Vec3::Z, yaw);
        if self.spec.env.start_speed_m_s > 0.0 {
            d.v = s0.dir * self.spec.env.start_speed_m_s;
        }
        let mut draw = DrawCell::default();
        if let Some(e) = self.randomize.as_ref().and_then(|r| r.params(&key)) {
            // Offset across the first segment; tilt about a horizontal body axis; velocity.
            d.p = d.p + s0.u * e.start_offset_m[0] + s0.w * e.start_offset_m[1];
            let (sa, ca) = libm::sincos(e.start_tilt_axis_rad);
            d.q =
                d.q.mul(Quat::from_axis_angle(
                    Vec3::new(ca, sa, 0.0),
                    e.start_tilt_rad,
                ))
                .normalize();
            d.v += Vec3::from_array(e.start_velocity_m_s);
            let x = RandomizeSpec::draw_of(&key, &e, &self.spec.vehicle, &self.spec.dynamics);
            draw = DrawCell::holding(old, x);
        }
        ring.clear();
        if self.np_window > 0 {
            let arc = duct.closest_centerline(d.p).arc_m;
            ring.resize(self.np_window as usize, arc);
        }
        let (addr, len) = duct.query_data();
        cell.hint = (addr as usize, len);
        FlightState {
            key,
            dynamics: d,
            target: 0,
            steps: 0,
            prev_action: [0.0; ACT_DIM],
            arc_ring: ring,
            duct: cell,
            draw,
        }
    }

    /// The current target waypoint of `s` (the last one once finished).
    #[inline]
    pub fn target_point(&self, s: &FlightState) -> Vec3 {
        let duct = self.duct(s);
        duct.waypoint((s.target as usize).min(duct.num_segments() - 1))
    }

    /// One step with the full breakdown (the [`Env::step`] of this env).
    pub fn step_info(&self, s: &FlightState, action: &[f32]) -> (FlightState, StepInfo) {
        let (dynamics, target, prev_action, info, arc) = self.advance(s, action);
        let mut next = FlightState {
            key: s.key,
            dynamics,
            target,
            steps: s.steps + 1,
            prev_action,
            arc_ring: s.arc_ring.clone(),
            duct: s.duct.clone(),
            draw: s.draw.clone(),
        };
        next.record_arc(arc);
        (next, info)
    }

    /// [`step_info`](Self::step_info) in place (no second state, no duct handle copied).
    pub fn step_info_mut(&self, s: &mut FlightState, action: &[f32]) -> StepInfo {
        let (dynamics, target, prev_action, info, arc) = self.advance(s, action);
        s.apply(dynamics, target, prev_action, arc);
        info
    }

    /// The step's new vehicle state, target index, executed action, breakdown and arc
    /// position along the centerline.
    fn advance(
        &self,
        s: &FlightState,
        action: &[f32],
    ) -> (DynState, u32, [f32; ACT_DIM], StepInfo, f64) {
        let duct = self.duct(s);
        let a = clip_action(action);
        let model = self.model_of(s);
        let cmd = model.action_to_rpm(if self.latency_of(s) { s.prev_action } else { a });
        let seg_i = (s.target as usize).min(duct.num_segments() - 1);
        let (seg_start, seg_dir, seg_u, seg_w) = duct.frame(seg_i);
        let walls;
        let wall_slice: &[WallPlane] = if self.spec.dynamics.wall_effect {
            let h = 0.5 * duct.side_m();
            walls = [
                WallPlane::new(seg_start + seg_u * h, -seg_u),
                WallPlane::new(seg_start - seg_u * h, seg_u),
                WallPlane::new(seg_start + seg_w * h, -seg_w),
                WallPlane::new(seg_start - seg_w * h, seg_w),
            ];
            &walls
        } else {
            &[]
        };
        let d0 = s.dynamics;
        let d1 = model.step(d0, cmd, wall_slice);
        let wp = duct.waypoint(seg_i);
        let env = &self.spec.env;
        let w = &self.weights;

        let p = d1.p;
        // One pass over the segments for the deviation, the entrance check and the sphere
        // collision test (each the single query's value bit for bit; see `Duct::probe`).
        let probe = duct.probe_near(p, seg_i);
        let to_wp0 = wp - d0.p;
        let dist0 = to_wp0.norm();
        let dir0 = if dist0 > 0.0 {
            to_wp0 * (1.0 / dist0)
        } else {
            Vec3::ZERO
        };
        let to_wp = wp - p;
        let up = d1.q.body_z();
        let fwd = d1.q.body_x();
        let (horiz, h_min) = if self.heading_velocity {
            (Vec3::new(d1.v.x, d1.v.y, 0.0), HEADING_MIN_SPEED_M_S)
        } else {
            (Vec3::new(to_wp.x, to_wp.y, 0.0), 0.0)
        };
        let hn = horiz.norm();
        let d_h = if hn > h_min {
            horiz * (1.0 / hn)
        } else {
            Vec3::ZERO
        };
        let v_err = d1.v - seg_dir * env.target_speed_m_s;

        let mut r = [0.0; NUM_TERMS];
        r[0] = w[0] * (p - d0.p).dot(dir0);
        r[2] = w[2] * libm::exp(-env.beta_v * v_err.norm());
        r[3] = w[3] * (env.alpha_yaw * fwd.dot(d_h) + env.alpha_level * up.z)
            / (env.alpha_yaw + env.alpha_level);
        r[4] = -w[4] * d1.w.norm2();
        let finite = d1.is_finite();
        let (target, info) = self.conclude(
            s.before(),
            duct,
            &a,
            &d1,
            finite,
            &probe,
            r,
            to_wp.norm2(),
            up.z,
        );
        (d1, target, a, info, probe.closest.arc_m)
    }

    /// The rest of a step after the vehicle moved: the terms that need the probe or the
    /// actions (`r[1]`, `r[5]`), violation, collision, waypoint pass, finish and time limit.
    /// `r` holds terms 0, 2, 3, 4; `finite` is `d1.is_finite()`; `to_wp2` = ‖target − p‖², `up_z`
    /// the body z axis' world z.
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    fn conclude(
        &self,
        s: Before,
        duct: &Duct,
        a: &[f32; ACT_DIM],
        d1: &DynState,
        finite: bool,
        probe: &Probe,
        mut r: Terms,
        to_wp2: f64,
        up_z: f64,
    ) -> (u32, StepInfo) {
        let env = &self.spec.env;
        let w = &self.weights;
        let closest = probe.closest;
        let da = [0, 1, 2, 3].map(|i| (a[i] - s.prev_action[i]) as f64);
        r[1] = -w[1] * closest.distance * self.inv_side;
        r[5] = -w[5] * (da[0] * da[0] + da[1] * da[1] + da[2] * da[2] + da[3] * da[3]);

        let mut target = s.target;
        let mut event = Event::None;
        let mut terminated = false;
        let collided = || match env.collision {
            CollisionMode::Sphere => probe.signed_distance <= self.bounding_radius,
            CollisionMode::Exact => duct.collides(d1.p, d1.q, &self.shape, env.collision),
        };
        let steps = s.steps + 1;
        // `past_arc` is NaN when the check is off: the comparison is then false.
        let stalled =
            steps > self.np_grace && probe.closest.arc_m - s.past_arc < env.no_progress_min_m;
        if !finite {
            event = Event::Violation(Violation::NonFinite);
        } else if up_z < self.cos_max_tilt {
            event = Event::Violation(Violation::Tilt);
        } else if probe.before_entrance {
            event = Event::Violation(Violation::Entrance);
        } else if collided() {
            event = Event::Collision;
        } else if stalled {
            event = Event::Violation(Violation::Stall);
        }
        if event != Event::None {
            r[8] = -w[8];
            terminated = true;
        } else if to_wp2 < self.wp_radius2 {
            r[6] = w[6];
            target += 1;
            event = Event::Waypoint;
            if target as usize == duct.num_segments() {
                r[7] = w[7];
                event = Event::Finish;
                terminated = true;
            }
        }
        if !finite {
            // Keep the reward finite: the terms of a non-finite state carry no information.
            r[..6].iter_mut().for_each(|x| *x = 0.0);
        }
        let truncated = !terminated && steps >= env.episode_steps;
        if truncated {
            event = Event::Timeout;
        }
        let reward = r.iter().sum();
        let info = StepInfo {
            step: Step {
                reward,
                terminated,
                truncated,
            },
            terms: r,
            event,
            deviation_m: if finite { closest.distance } else { f64::NAN },
        };
        (target, info)
    }
}

/// One executed action value: clipped to [−1, 1], NaN read as 0. Written as `clamp`'s two
/// selects after the NaN test (the same values), a form that compiles to vector instructions
/// over an array.
#[inline(always)]
fn clip_value(v: f32) -> f32 {
    let v = if v.is_nan() { 0.0 } else { v };
    let v = if v < -1.0 { -1.0 } else { v };
    if v > 1.0 {
        1.0
    } else {
        v
    }
}

/// The executed action: each value [`clip_value`]d.
#[inline(always)]
fn clip_action(action: &[f32]) -> [f32; ACT_DIM] {
    [0, 1, 2, 3].map(|i| clip_value(action[i]))
}

/// The observation row from the scaled relative position, the body-frame unit vector to the
/// target, the attitude, the scaled body velocity and rates and the last action (clipping the
/// scaled values to ±1).
#[inline(always)]
fn obs_row(
    rel: Vec3,
    rel_b: Vec3,
    q: Quat,
    v_b: Vec3,
    w: Vec3,
    prev_action: [f32; ACT_DIM],
) -> [f32; OBS_DIM] {
    [
        clip1(rel.x),
        clip1(rel.y),
        clip1(rel.z),
        rel_b.x as f32,
        rel_b.y as f32,
        rel_b.z as f32,
        q.w as f32,
        q.x as f32,
        q.y as f32,
        q.z as f32,
        clip1(v_b.x),
        clip1(v_b.y),
        clip1(v_b.z),
        clip1(w.x),
        clip1(w.y),
        clip1(w.z),
        prev_action[0],
        prev_action[1],
        prev_action[2],
        prev_action[3],
    ]
}

/// Writes an observation row, non-finite values as 0.
#[inline(always)]
fn write_obs(o: &[f32; OBS_DIM], obs: &mut [f32]) {
    obs[..OBS_DIM].copy_from_slice(o);
    if !o.iter().all(|x| x.is_finite()) {
        obs[..OBS_DIM]
            .iter_mut()
            .for_each(|x| *x = if x.is_finite() { *x } else { 0.0 });
    }
}

#[inline]
fn clip1(x: f64) -> f32 {
    x.clamp(-1.0, 1.0) as f32
}

impl Env for DuctFlight {
    type State = FlightState;

    fn obs_dim(&self) -> usize {
        OBS_DIM
    }

    fn act_dim(&self) -> usize {
        ACT_DIM
    }

    fn reset(&self, key: &EpisodeKey) -> FlightState {
        self.start_state(*key, Arc::new(self.duct_for(key)))
    }

    fn level_at(&self, progress: u64) -> u32 {
        self.spec.curriculum.level_at(progress)
    }

    fn check_state(&self, s: &FlightState) -> Result<(), String> {
        if s.key.level as usize >= self.level_ducts.len() || (s.key.eval && s.key.level != 0) {
            return Err(format!(
                "curriculum level {} (this spec's training episodes have 0..={}, evaluation \
                 episodes 0)",
                s.key.level,
                self.level_ducts.len() - 1
            ));
        }
        let segments = self.spec.duct.segments;
        if s.target >= segments {
            return Err(format!(
                "target waypoint {} (a running episode's is 0..{segments})",
                s.target
            ));
        }
        if s.steps >= self.spec.env.episode_steps {
            return Err(format!(
                "{} steps taken (a running episode's are 0..{})",
                s.steps, self.spec.env.episode_steps
            ));
        }
        if s.arc_ring.len() != self.np_window as usize || !s.arc_ring.iter().all(|x| x.is_finite())
        {
            return Err(format!(
                "a no-progress ring of {} values (this spec's window holds {}, all finite)",
                s.arc_ring.len(),
                self.np_window
            ));
        }
        if !s.dynamics.is_finite() || !s.prev_action.iter().all(|a| (-1.0..=1.0).contains(a)) {
            return Err("a non-finite vehicle state or an action outside [-1, 1]".into());
        }
        Ok(())
    }

    fn state_memory(&self, s: &FlightState, f: &mut dyn FnMut(*const u8, usize)) {
        let d = self.duct(s);
        f(Arc::as_ptr(d) as *const u8, std::mem::size_of::<Duct>());
        d.memory(f);
    }

    fn reset_into(&self, key: &EpisodeKey, s: &mut FlightState) {
        // The old duct, when no one else holds it, is redrawn in place (`Duct::regenerate`:
        // the same duct as `duct_for`, no allocation), and the state restarted in its cell
        // (no second initialisation of the cell's `OnceLock`).
        let Some(duct) = s.duct.duct.get_mut().and_then(Arc::get_mut) else {
            *s = self.reset(key);
            return;
        };
        let mut rng = key.stream(Component::DuctGen, Component::EvalDuct);
        duct.regenerate(self.duct_spec_at(key.level), &mut rng)
            .unwrap_or_else(|e| duct_failure(key, e));
        let ring = std::mem::take(&mut s.arc_ring);
        let old = std::mem::take(&mut s.draw);
        *s = self.start_in(*key, std::mem::take(&mut s.duct), ring, old);
    }

    fn observe(&self, s: &FlightState, obs: &mut [f32]) {
        let env = &self.spec.env;
        let d = &s.dynamics;
        let rel = self.target_point(s) - d.p;
        let n = rel.norm();
        let rel_b =
            d.q.inverse_rotate(if n > 0.0 { rel * (1.0 / n) } else { Vec3::ZERO });
        let v_b = d.q.inverse_rotate(d.v);
        let (ps, vs, ws) = (env.pos_obs_scale, env.vel_obs_scale, env.ang_obs_scale);
        let o = obs_row(rel * ps, rel_b, d.q, v_b * vs, d.w * ws, s.prev_action);
        write_obs(&o, obs);
        self.add_noise_of(s, obs);
    }

    fn step(&self, s: &FlightState, action: &[f32]) -> (FlightState, Step) {
        let (n, info) = self.step_info(s, action);
        (n, info.step)
    }

    fn step_mut(&self, s: &mut FlightState, action: &[f32]) -> Step {
        self.step_info_mut(s, action).step
    }

    fn step_many(&self, states: &mut [FlightState], actions: &[f32], out: &mut [Step]) {
        if states.len() == LANES && self.lanes_step() {
            self.advance4(states, actions, out, |_, _| {});
            return;
        }
        for (k, (s, o)) in states.iter_mut().zip(out.iter_mut()).enumerate() {
            *o = self
                .step_info_mut(s, &actions[k * ACT_DIM..(k + 1) * ACT_DIM])
                .step;
        }
    }

    fn observe_many(&self, states: &[FlightState], obs: &mut [f32]) {
        if states.len() == LANES {
            self.observe4(states, obs);
            // `observe` adds the noise to the written row: the same values here.
            if self.obs_noise.is_some() || self.randomize.is_some() {
                self.add_noise4(states, obs);
            }
            return;
        }
        for (s, o) in states.iter().zip(obs.chunks_exact_mut(OBS_DIM)) {
            self.observe(s, o);
        }
    }

    fn prefetch(&self, s: &FlightState, deep: bool) {
        // A randomised episode's draw (its model and noise) lives in its own allocation.
        if !deep {
            if let Some(d) = s.draw.0.get() {
                // What a step reads of it, a fixed count of lines (the draw is line-aligned).
                let p = Arc::as_ptr(d) as *const u8;
                for line in 0..EpisodeDraw::HOT_BYTES.div_ceil(64) {
                    crate::sim::duct::prefetch_line(p.wrapping_add(64 * line));
                }
            }
        }
        let (addr, len) = s.duct.hint;
        if deep && addr != 0 {
            // The first call asked for everything.
            return;
        }
        match s.duct.duct.get() {
            // Everything at once: the duct's header and (from the hint, no dependent load)
            // its query data.
            Some(d) if !deep && addr != 0 => {
                let head = Arc::as_ptr(d) as *const u8;
                crate::sim::duct::prefetch_line(head);
                crate::sim::duct::prefetch_line(head.wrapping_add(64));
                // The target segment's block of the probe data: the one a step reads unless
                // the drone is near another block (see `Duct::probe_near`).
                // (A finished episode's target is past the last block: the step clamps it.)
                let block = crate::sim::duct::PROBE_BLOCK_BYTES;
                let b = s.target as usize / crate::base::lanes::LANES;
                let b = if b * block < len {
                    b
                } else {
                    (len / block).saturating_sub(1)
                };
                // The lines of the block a step reads (blocks are line-aligned): a fixed count
                // either way, so the loop unrolls.
                let at = addr + b * block;
                let lines = |n: usize| {
                    for line in 0..n {
                        crate::sim::duct::prefetch_line((at + 64 * line) as *const u8);
                    }
                };
                if self.planar {
                    lines(crate::sim::duct::PROBE_PLANAR_BYTES / 64);
                } else {
                    lines(crate::sim::duct::PROBE_AXES_BYTES / 64);
                }
            }
            // No hint: the header first, then through it.
            Some(d) if deep => d.prefetch(),
            Some(d) => crate::sim::duct::prefetch_line(Arc::as_ptr(d) as *const u8),
            None => {}
        }
    }
}

impl DuctFlight {
    /// Control step length, s.
    pub fn dt(&self) -> f64 {
        self.dt
    }
    /// The collision mode in use.
    pub fn collision_mode(&self) -> CollisionMode {
        self.spec.env.collision
    }
}

#[cfg(test)]
mod tests;
