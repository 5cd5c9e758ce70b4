//! The duct: a procedurally generated square tube (SPEC §3, paper §III-B). Pure geometry.
//!
//! # Construction
//! A duct is `N_s` straight segments of square cross-section (side `R_d`). Segment 0 starts at
//! the origin with direction `initial_direction`; its cross-section frame is
//! `w = plane_normal`, `u = w × dir` (so `(dir, u, w)` is right-handed). Each further segment's
//! frame is the previous one rotated by Rodrigues' formula (paper Eq. 4) about `k` by an angle
//! θ uniform in the open interval (−max_turn, max_turn); `k` is the plane normal (planar ducts)
//! or a random unit vector ⟂ the current direction (`axis = "random"`). Because `k ⟂ dir`, the
//! reflection in the bisector ("mitre") plane maps one prism onto the next: joints are mitred
//! and watertight.
//!
//! Draw order per attempt (part of the value-stability contract): for each segment `i`, if
//! `i > 0`: [`random` axis only: the axis angle φ, `uniform()·2π`], then θ (`uniform()` mapped
//! to the open interval, redrawn while outside it); then the length (`range(min, max)`). An
//! attempt is rejected and redrawn from the same stream when (a) two non-adjacent segments'
//! centerlines come closer than `separation_factor × side_m`, (b) a segment is so short that
//! its two mitre planes meet inside its walls, or (c) the free space of a segment (ends extended
//! by [`END_EXTENSION_FACTOR`]` × side_m`) comes within the wall thickness of a non-adjacent
//! segment (separating-axis test in f64). (c) keeps the walls of one segment out of another
//! segment's free space, which the collision tests rely on.
//!
//! # Free space and queries
//! Free space is the union of the mitred segment prisms; both ends are open. Segment `i`'s
//! *slab* is the region between its entry and exit mitre planes; its prism is the slab ∩ the
//! infinite square tube of its cross-section. The signed distance (positive inside) is
//! `max_i (R_d/2 − max(|a_i|, |b_i|))` over the slabs containing the point, where `a_i`, `b_i`
//! are the point's cross-section coordinates. Inside, that is a lower bound of the Euclidean
//! distance to the walls (exact in the straight parts; near a joint the reflection argument in
//! `collision.rs` shows the ball stays in the two prisms). The first and last slabs are
//! extended beyond the open ends by `E = END_EXTENSION_FACTOR × side_m`, with a virtual cap at
//! `E`, so a drone straddling an end plane is not "in a wall"; whether a point has left through
//! an end is reported by [`Duct::locate`].

use crate::base::lanes::{F4, LANES, M4, V3};
use crate::base::math::Vec3;
use crate::base::seed::Stream;
use crate::base::validate::Validator;
use serde::{Deserialize, Serialize};
use std::sync::OnceLock;

/// How the turn axis between segments is chosen.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum TurnAxis {
    /// The plane normal `duct.plane_normal` (planar ducts, the paper). Default.
    #[default]
    Plane,
    /// A random unit vector perpendicular to the current direction (3D ducts; our extension).
    Random,
}

/// `[duct]`: duct generation parameters.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DuctSpec {
    /// Side of the square cross-section R_d, m (default 0.5; paper).
    pub side_m: f64,
    /// Number of straight segments N_s = number of waypoints (default 7).
    pub segments: u32,
    /// Segment length range [min, max], m, drawn uniformly (default [1.0, 2.5]; our choice).
    pub segment_length_m: [f64; 2],
    /// Turn angles are uniform in the open interval (−max, max), degrees (default 90; paper).
    pub max_turn_deg: f64,
    /// Turn axis: `"plane"` (default) or `"random"`.
    pub axis: TurnAxis,
    /// Plane normal for planar ducts, world frame (default [0, 0, 1], world up).
    pub plane_normal: [f64; 3],
    /// Direction of the first segment, world frame, ⟂ plane_normal (default [1, 0, 0]).
    pub initial_direction: [f64; 3],
    /// Non-adjacent segments' centerlines must stay this many `side_m` apart (default 1.0).
    pub separation_factor: f64,
    /// Redraws allowed before generation gives up (default 10000).
    pub max_redraws: u32,
}

impl Default for DuctSpec {
    fn default() -> Self {
        DuctSpec {
            side_m: 0.5,
            segments: 7,
            segment_length_m: [1.0, 2.5],
            max_turn_deg: 90.0,
            axis: TurnAxis::Plane,
            plane_normal: [0.0, 0.0, 1.0],
            initial_direction: [1.0, 0.0, 0.0],
            separation_factor: 1.0,
            max_redraws: 10_000,
        }
    }
}

impl DuctSpec {
    /// Checks ranges and consistency; `at` is the section's dotted path.
    pub fn validate(&self, v: &mut Validator, at: &str) {
        v.range_open_lo(&format!("{at}.side_m"), self.side_m, 0.0, 10.0, "m");
        v.int_range(&format!("{at}.segments"), self.segments as u64, 1, 64);
        let [lo, hi] = self.segment_length_m;
        v.check(
            &format!("{at}.segment_length_m"),
            lo.is_finite() && hi.is_finite() && lo > 0.0 && lo <= hi && hi <= 100.0,
            format!("[{lo}, {hi}]"),
            "allowed [min, max] with 0 < min <= max <= 100 m",
        );
        v.range_open_lo(
            &format!("{at}.max_turn_deg"),
            self.max_turn_deg,
            0.0,
            90.0,
            "degrees",
        );
        v.range(
            &format!("{at}.separation_factor"),
            self.separation_factor,
            0.0,
            10.0,
            "× side_m",
        );
        v.int_range(
            &format!("{at}.max_redraws"),
            self.max_redraws as u64,
            1,
            1_000_000,
        );
        // The generator's frame (it refuses these too, but a run must not get that far).
        let n = Vec3::from_array(self.plane_normal);
        let usable = n.is_finite() && n.norm2() > 1e-18;
        v.check(
            &format!("{at}.plane_normal"),
            usable,
            format!("{:?}", self.plane_normal),
            "allowed a finite, non-zero direction",
        );
        if usable {
            let n = n.normalize();
            let d0 = Vec3::from_array(self.initial_direction);
            let d0 = d0 - n * d0.dot(n);
            v.check(
                &format!("{at}.initial_direction"),
                d0.is_finite() && d0.norm2() > 1e-18,
                format!("{:?}", self.initial_direction),
                "allowed a finite direction not parallel to plane_normal",
            );
        }
    }
}

/// Wall thickness of the parry3d wall solids, m (our choice; thin, because the exact test also
/// flags a drone whose centre has left the free space, so walls cannot be tunnelled through).
pub const WALL_THICKNESS_M: f64 = 0.01;

/// Margin of the generator's skip tests, m: a bound must clear its threshold by this much
/// (≫ the ≈1e-15 m rounding of the bound) before the exact test is skipped.
const SKIP_MARGIN_M: f64 = 1e-9;

/// Margin of the probe's block bounds, m (≫ their rounding, ≈1e-15 m).
const BOUND_SLACK_M: f64 = 1e-6;

/// The open ends' slabs extend this many `side_m` beyond the end planes (virtual cap there).
pub const END_EXTENSION_FACTOR: f64 = 1.0;

/// One straight segment, world frame, metres.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Segment {
    /// Start point on the centerline (the previous segment's end).
    pub start: Vec3,
    /// End point on the centerline (this segment's waypoint).
    pub end: Vec3,
    /// Unit direction, `end − start = length_m · dir`.
    pub dir: Vec3,
    /// Unit cross-section axis ⟂ `dir` (for planar ducts: in the plane, to the left).
    pub u: Vec3,
    /// Unit cross-section axis, `w = dir × u` (for planar ducts: the plane normal).
    pub w: Vec3,
    /// Length, m.
    pub length_m: f64,
    /// Turn from the previous segment's direction, rad, in (−max_turn, max_turn); 0 for the first.
    pub turn_rad: f64,
    /// Arc length of `start` along the centerline, m.
    pub arc_start_m: f64,
}

/// [`Geom`] of four consecutive segments, one per lane (the probe's data: it tests four
/// segments at once). Lanes past the last segment hold NaN.
#[derive(Clone, Copy, Debug, Default)]
#[repr(C, align(64))]
struct GeomLanes {
    /// A sphere `(centre x, y, z, radius)` holding the slab regions of all the *other* blocks
    /// (with two blocks: the other one's `bound`): a probe that tests this block first skips
    /// the rest at once by it, from a line it reads anyway.
    rest: [f64; 4],
    /// Lane 0's entry mitre normal; lane k > 0's is lane k − 1's exit normal (the generator
    /// computes both from the same two directions, the same bits), so it is not stored.
    m_in0: [f64; 3],
    s: V3,
    d: V3,
    m_out: V3,
    c_out: F4,
    len: F4,
    arc0: F4,
    /// The cross-section axes: a planar duct derives them (`w = n`, `u = n × d`, the
    /// generator's formulas; [`Duct::axes`]) and never writes nor reads these lines, so a
    /// step touches [`PROBE_PLANAR_BYTES`] of the block.
    u: V3,
    w: V3,
    /// A sphere `(centre x, y, z, radius)` holding each segment's slab region within the
    /// cross-section (the prism, open ends extended by E): the probe skips this block by it
    /// when `rest` did not skip all (more than two blocks only).
    bound: [f64; 4],
}

impl GeomLanes {
    /// The entry mitre normals of the four lanes.
    #[inline(always)]
    fn m_in(&self) -> V3 {
        let (o, m) = (&self.m_out, &self.m_in0);
        let shift = |first: f64, v: &F4| F4([first, v.0[0], v.0[1], v.0[2]]);
        V3 {
            x: shift(m[0], &o.x),
            y: shift(m[1], &o.y),
            z: shift(m[2], &o.z),
        }
    }

    /// No segment: every lane NaN (the spheres zero).
    const EMPTY: GeomLanes = {
        let nan = F4([f64::NAN; LANES]);
        let nan3 = V3 {
            x: nan,
            y: nan,
            z: nan,
        };
        GeomLanes {
            rest: [0.0; 4],
            m_in0: [f64::NAN; 3],
            s: nan3,
            d: nan3,
            m_out: nan3,
            c_out: nan,
            len: nan,
            arc0: nan,
            u: nan3,
            w: nan3,
            bound: [0.0; 4],
        }
    };

    /// Sets every lane to `geom[4 b .. 4 b + 4]`, NaN past the last segment (the spheres
    /// `rest` and `bound` are left alone, and `u`, `w` too unless `axes`): a block built in
    /// place, not copied.
    fn fill(&mut self, geom: &[Geom], b: usize, axes: bool) {
        let segs = &geom[LANES * b..(LANES * (b + 1)).min(geom.len())];
        let m0 = segs.first().expect("a block has a segment").m_in;
        self.m_in0 = [m0.x, m0.y, m0.z];
        let set = |v: &mut V3, k: usize, x: Vec3| {
            (v.x.0[k], v.y.0[k], v.z.0[k]) = (x.x, x.y, x.z);
        };
        let nan3 = Vec3::new(f64::NAN, f64::NAN, f64::NAN);
        for k in 0..LANES {
            let g = segs.get(k);
            debug_assert!(
                k == 0 || g.is_none() || segs[k - 1].m_out == segs[k].m_in,
                "mitre normals of a joint differ"
            );
            let v = |f: fn(&Geom) -> Vec3| g.map_or(nan3, f);
            let x = |f: fn(&Geom) -> f64| g.map_or(f64::NAN, f);
            set(&mut self.s, k, v(|g| g.s));
            set(&mut self.d, k, v(|g| g.d));
            if axes {
                set(&mut self.u, k, v(|g| g.u));
                set(&mut self.w, k, v(|g| g.w));
            }
            set(&mut self.m_out, k, v(|g| g.m_out));
            self.c_out.0[k] = x(|g| g.c_out);
            self.len.0[k] = x(|g| g.len);
            self.arc0.0[k] = x(|g| g.arc0);
        }
    }
}

/// Bytes of one block of four segments in the probe data ([`Duct::query_data`] is a whole
/// number of them).
pub(crate) const PROBE_BLOCK_BYTES: usize = std::mem::size_of::<GeomLanes>();

/// The bytes of a block a step reads in a planar duct (all but the stored axes and the
/// block's own sphere; a whole number of cache lines).
pub(crate) const PROBE_PLANAR_BYTES: usize = std::mem::offset_of!(GeomLanes, u);
/// The bytes of a block a step reads in a random-axis duct (all but the block's own sphere).
pub(crate) const PROBE_AXES_BYTES: usize = std::mem::offset_of!(GeomLanes, bound);
const _: () = assert!(
    PROBE_PLANAR_BYTES.is_multiple_of(64)
        && PROBE_AXES_BYTES.is_multiple_of(64)
        && PROBE_PLANAR_BYTES < PROBE_AXES_BYTES
        && PROBE_AXES_BYTES < PROBE_BLOCK_BYTES
);

/// Precomputed per-segment data of the hot queries (all unit normals point "forward").
#[derive(Clone, Copy, Debug)]
struct Geom {
    s: Vec3,
    d: Vec3,
    u: Vec3,
    w: Vec3,
    /// Entry mitre normal (plane through `s`).
    m_in: Vec3,
    /// Exit mitre normal; exit plane is `(p − s)·m_out = c_out`.
    m_out: Vec3,
    c_out: f64,
    len: f64,
    arc0: f64,
}

/// Segment `g`'s closest point to `p` (`r = p − s`): squared distance and position `t` along it.
#[inline(always)]
fn centerline_candidate(g: &Geom, r: Vec3) -> (f64, f64) {
    let t = fmin(fmax(r.dot(g.d), 0.0), g.len);
    let q = r - g.d * t;
    (q.norm2(), t)
}

/// The open-end terms of segment `i` of `n` (`ext` = E): slab tests `f_in + ext_in >= 0`,
/// `f_out − ext_out <= 0` (E at the open ends, else 0) and caps `min(lat, f_in + cap_in,
/// cap_out − f_out)` (E at the open ends, else +∞). Derived, not stored: a step reads less.
#[inline(always)]
fn end_terms(i: usize, n: usize, ext: f64) -> (f64, f64, f64, f64) {
    let (first, last) = (i == 0, i + 1 == n);
    (
        if first { ext } else { 0.0 },
        if last { ext } else { 0.0 },
        if first { ext } else { f64::INFINITY },
        if last { ext } else { f64::INFINITY },
    )
}

/// The closest centerline point to a query point.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ClosestPoint {
    /// The point on the centerline, m.
    pub point: Vec3,
    /// Euclidean distance from the query point, m.
    pub distance: f64,
    /// Arc length of `point` along the centerline from the duct's start, m.
    pub arc_m: f64,
    /// Index of the segment holding `point` (first one on ties).
    pub segment: usize,
}

/// What one env step asks of the duct at a point, computed in one pass over the segments
/// ([`Duct::probe`]); each field equals the result of its own query bit for bit.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Probe {
    /// [`Duct::closest_centerline`].
    pub closest: ClosestPoint,
    /// [`Duct::signed_distance`], m.
    pub signed_distance: f64,
    /// `locate(p) == Location::BeforeEntrance`.
    pub before_entrance: bool,
}

/// Where a point is relative to the duct.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Location {
    /// Inside the free space, in the prism of this segment (the first one on shared faces).
    Inside {
        /// Segment index.
        segment: usize,
    },
    /// Behind the entrance plane, within the entrance opening's square and at most
    /// `E = END_EXTENSION_FACTOR × side_m` behind it (left through the entrance).
    BeforeEntrance,
    /// Beyond the exit plane, within the exit opening's square and at most `E` beyond it (left
    /// through the exit).
    PastExit,
    /// Outside the free space and not just beyond an open end: in or beyond a wall (or farther
    /// than `E` beyond an end).
    Outside,
}

/// Why generation failed.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum GenerateError {
    /// Plane normal or initial direction unusable (zero, or parallel to each other).
    #[error("{0}")]
    BadFrame(String),
    /// Every attempt was rejected.
    #[error(
        "no valid duct in {attempts} attempts (last rejection: {last}); allow longer segments, \
         smaller turns, a smaller separation_factor or more max_redraws"
    )]
    NoValidDuct {
        /// Attempts made (1 + max_redraws).
        attempts: u64,
        /// The last attempt's rejection reason.
        last: String,
    },
}

/// A generated duct with precomputed query data. Immutable; `Sync`.
#[derive(Debug)]
pub struct Duct {
    side_m: f64,
    half: f64,
    /// `END_EXTENSION_FACTOR × side_m`, m.
    ext: f64,
    /// Number of segments.
    nseg: usize,
    /// The unit plane normal `n` of a planar duct (`axis = "plane"`), whose cross-section
    /// axes are derived, not stored ([`Duct::axes`]); `None` for `axis = "random"`.
    plane: Option<Vec3>,
    /// The per-segment query data four segments a block, in lanes: all a step reads
    /// ([`Duct::query_data`]), and with `turns` all the duct stores.
    lanes: Vec<GeomLanes>,
    /// Each segment's turn from the previous one, rad.
    turns: Vec<f64>,
    redraws: u32,
    /// The segments, waypoints and per-segment geometry one struct a segment, built from
    /// `lanes` when first asked for (a batch env's reset writes only what a step reads).
    aos: OnceLock<Aos>,
    /// parry3d wall solids, built on first use by the exact collision test.
    pub(crate) walls: OnceLock<crate::sim::collision::Walls>,
}

impl Clone for Duct {
    fn clone(&self) -> Self {
        Duct {
            side_m: self.side_m,
            half: self.half,
            ext: self.ext,
            nseg: self.nseg,
            plane: self.plane,
            lanes: self.lanes.clone(),
            turns: self.turns.clone(),
            redraws: self.redraws,
            aos: OnceLock::new(),
            walls: OnceLock::new(),
        }
    }
}

/// A duct's per-segment data one struct a segment ([`Duct::segments`] and the scalar queries).
#[derive(Debug)]
struct Aos {
    segments: Vec<Segment>,
    geom: Vec<Geom>,
    waypoints: Vec<Vec3>,
}

/// Buffers [`Duct::build`] reuses from one duct to the next (per thread: no allocation per
/// duct; nothing carries over but capacity).
#[derive(Default)]
struct BuildScratch {
    /// The attempt's segments, as drawn.
    segments: Vec<Segment>,
    /// Their query geometry.
    geom: Vec<Geom>,
    /// Centres and radii of the centerline segments' bounding spheres, four a block (NaN
    /// past the last segment).
    spheres: Vec<(V3, F4)>,
    /// Each wall solid's corners ([`Duct::prism_lanes`]).
    corners: Vec<(V3, V3)>,
    /// Wall solids' polytopes, built when a pair first needs them.
    solid: Vec<Option<Poly>>,
    /// Wall solids' bounding spheres (centre, radius), one per segment and four a block (NaN
    /// past the last).
    hull: Vec<(Vec3, f64)>,
    hull4: Vec<(V3, F4)>,
    /// Wall reach bounds, one per segment and four a block (NaN past the last).
    reach: Vec<f64>,
    reach4: Vec<F4>,
}

thread_local! {
    static SCRATCH: std::cell::RefCell<BuildScratch> = std::cell::RefCell::new(BuildScratch::default());
}

/// The running minimum and maximum of [`Duct::probe_lanes`], one set per lane.
struct ProbeLanes {
    /// Smallest squared centerline distance.
    best: F4,
    /// Its position along its segment, m.
    bt: F4,
    /// Its segment index (exact in f64).
    bi: F4,
    /// Largest slab term.
    sd: F4,
    /// `p` lies in some prism.
    inside: M4,
}

/// Why an attempt was rejected (worded by `Display` only when every attempt failed).
#[derive(Debug)]
enum Reject {
    /// (a): centerlines of segments `i` and `j` are `dist` apart, less than `min_sep`.
    Separation {
        i: usize,
        j: usize,
        dist: f64,
        min_sep: f64,
    },
    /// (b): segment `i` is too short for its mitred joints.
    Short { i: usize },
    /// (c): segment `i`'s free space touches segment `j`'s walls.
    Touch { i: usize, j: usize },
}

impl std::fmt::Display for Reject {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match *self {
            Reject::Separation {
                i,
                j,
                dist,
                min_sep,
            } => write!(
                f,
                "segments {i} and {j} are {dist:.4} m apart (< {min_sep} m)"
            ),
            Reject::Short { i } => write!(f, "segment {i} is too short for its mitred joints"),
            Reject::Touch { i, j } => {
                write!(f, "segment {i}'s free space touches segment {j}'s walls")
            }
        }
    }
}

/// A convex polytope for the separating-axis test: 8 vertices, 4 face-normal directions, 5 edge
/// directions.
struct Poly {
    v: [Vec3; 8],
    n: [Vec3; 4],
    e: [Vec3; 5],
}

impl Duct {
    /// Draws a duct from `rng` (see the module docs for the draw order and the redraw rule).
    ///
    /// Deterministic: the same spec and stream state give the same duct, bit for bit.
    pub fn generate(spec: &DuctSpec, rng: &mut Stream) -> Result<Duct, GenerateError> {
        let mut duct = Duct {
            side_m: 0.0,
            half: 0.0,
            ext: 0.0,
            nseg: 0,
            plane: None,
            lanes: Vec::new(),
            turns: Vec::new(),
            redraws: 0,
            aos: OnceLock::new(),
            walls: OnceLock::new(),
        };
        duct.regenerate(spec, rng)?;
        Ok(duct)
    }

    /// [`generate`](Self::generate) into this duct, reusing its buffers (a batch env's reset
    /// redraws its old duct in place: no allocation, memory the step just read). The same
    /// duct, bit for bit, as `generate`. After an `Err` the duct is unusable.
    pub fn regenerate(&mut self, spec: &DuctSpec, rng: &mut Stream) -> Result<(), GenerateError> {
        self.walls = OnceLock::new();
        self.aos = OnceLock::new();
        let n = Vec3::from_array(spec.plane_normal);
        if !n.is_finite() || n.norm2() <= 1e-18 {
            return Err(GenerateError::BadFrame(format!(
                "duct.plane_normal = {:?} is not a usable direction",
                spec.plane_normal
            )));
        }
        let n = n.normalize();
        self.plane = match spec.axis {
            TurnAxis::Plane => Some(n),
            TurnAxis::Random => None,
        };
        let d0 = Vec3::from_array(spec.initial_direction);
        let d0 = d0 - n * d0.dot(n);
        if !d0.is_finite() || d0.norm2() <= 1e-18 {
            return Err(GenerateError::BadFrame(format!(
                "duct.initial_direction = {:?} must be a direction not parallel to plane_normal",
                spec.initial_direction
            )));
        }
        let d0 = d0.normalize();
        let attempts = 1 + spec.max_redraws as u64;
        let mut last = None;
        SCRATCH.with(|sc| {
            let sc = &mut *sc.borrow_mut();
            for attempt in 0..attempts {
                draw(spec, rng, n, d0, &mut sc.segments);
                match self.build_with(sc, spec.side_m, attempt as u32, spec.separation_factor) {
                    Ok(()) => return Ok(()),
                    Err(why) => last = Some(why),
                }
            }
            // Worded only now: most rejected attempts are followed by an accepted one.
            let last = last.map_or_else(String::new, |r| r.to_string());
            Err(GenerateError::NoValidDuct { attempts, last })
        })
    }

    /// The duct of `--index index` for master seed `master`: the one drawn from
    /// `stream(master, Component::DuctGen, index, 0)`, i.e. the first duct env `index` gets in
    /// training. `index < 65536`.
    pub fn for_index(spec: &DuctSpec, master: u64, index: u32) -> Result<Duct, GenerateError> {
        let mut rng =
            crate::base::seed::stream(master, crate::base::seed::Component::DuctGen, index, 0);
        Duct::generate(spec, &mut rng)
    }

    /// Validates the segments drawn into `sc` (this thread's reusable buffers) and stores
    /// their query data; `Err` holds the rejection reason.
    fn build_with(
        &mut self,
        sc: &mut BuildScratch,
        side_m: f64,
        redraws: u32,
        sep_factor: f64,
    ) -> Result<(), Reject> {
        let segments = &sc.segments;
        let nseg = segments.len();
        let half = 0.5 * side_m;
        let ext = END_EXTENSION_FACTOR * side_m;
        // (a) centerline separation of non-adjacent segments. A pair whose bounding spheres
        // (centre at the midpoint, radius half the length) are farther apart than `min_sep`
        // plus a margin far above the rounding error cannot be rejected: skip its exact
        // distance (same decisions, fewer divisions).
        let min_sep = sep_factor * side_m;
        // Centre and radius of each centerline segment's bounding sphere; a pair is "far" when
        // the centres are more than `clearance` plus both radii apart (compared squared).
        // Four `j` at a time: each lane is the scalar test's operations in its order.
        let nb = nseg.div_ceil(LANES);
        sphere_blocks(&mut sc.spheres, nseg, |i| {
            let s = &segments[i];
            ((s.start + s.end) * 0.5, 0.5 * s.length_m)
        });
        let spheres = &sc.spheres;
        let sphere = |i: usize| {
            let (s, k) = (&spheres[i / LANES], i % LANES);
            (Vec3::new(s.0.x.0[k], s.0.y.0[k], s.0.z.0[k]), s.1 .0[k])
        };
        // Bit k: pair (i, 4 jb + k) is not far (`!(d² > reach²)`, so NaN is not far).
        // Only lanes that are segments `j` with |i − j| ≥ 2 are asked for.
        let near = |i: usize,
                    (ci, ri): (Vec3, f64),
                    blocks: &[(V3, F4)],
                    jb: usize,
                    clearance: F4|
         -> u32 {
            let (cj, rj) = blocks[jb];
            let reach = clearance + F4::splat(ri) + rj + F4::splat(SKIP_MARGIN_M);
            let far = (V3::splat(ci) - cj).norm2().gt(reach * reach);
            let base = LANES * jb;
            // Lanes of segments, but not i − 1, i, i + 1: with d = i + 2 − base, bit j − base
            // of `(0b111 << d) >> 3` is set for those j (blocks farther away have none).
            let segs = (1u32 << (nseg - base).min(LANES)) - 1;
            let close = if i + 2 < base || i + 2 - base > LANES + 3 {
                0
            } else {
                (0b111u32 << (i + 2 - base)) >> 3
            };
            !far.bits() & segs & !close
        };
        for i in 0..nseg {
            let si = sphere(i);
            for jb in (i + 2) / LANES..nb {
                let mut m = near(i, si, spheres, jb, F4::splat(min_sep));
                while m != 0 {
                    let j = LANES * jb + m.trailing_zeros() as usize;
                    m &= m - 1;
                    if j < i {
                        continue;
                    }
                    let (a, b) = (&segments[i], &segments[j]);
                    let dist = segment_distance(a.start, a.end, b.start, b.end);
                    if dist < min_sep {
                        return Err(Reject::Separation {
                            i,
                            j,
                            dist,
                            min_sep,
                        });
                    }
                }
            }
        }
        let geom = &mut sc.geom;
        geom.clear();
        // A joint's normal is computed once: the exit normal of one segment is the entry
        // normal of the next.
        let mut m_in = segments.first().map_or(Vec3::ZERO, |s| s.dir);
        for (i, s) in segments.iter().enumerate() {
            let m_out = if i + 1 == nseg {
                s.dir
            } else {
                (s.dir + segments[i + 1].dir).normalize()
            };
            geom.push(Geom {
                s: s.start,
                d: s.dir,
                u: s.u,
                w: s.w,
                m_in,
                m_out,
                c_out: (s.end - s.start).dot(m_out),
                len: s.length_m,
                arc0: s.arc_start_m,
            });
            m_in = m_out;
        }
        let geom = &sc.geom;
        self.nseg = nseg;
        self.turns.clear();
        self.turns.extend(segments.iter().map(|s| s.turn_rad));
        self.side_m = side_m;
        self.half = half;
        self.ext = ext;
        self.redraws = redraws;
        let duct = self;
        // (b) non-degenerate prisms, at the outer face of the wall solids (used by (b), (c)
        // and the broad-phase bound), and an upper bound of each wall solid's distance from
        // its centerline segment, used by (c) and the probe's block bounds: a corner at `off`
        // (|off|² = 2·outer²) across and `t` along the axis is `√(|off|² + excess(t)²)` from
        // the segment, excess the part of `t` outside [0, len] (the corner's mitre offset
        // t_in or t_out; `off ⟂ dir` to rounding). The slack covers rounding (≈1e-15 m) many
        // times over. (The exact maximum, which the exact collision test's broad phase uses,
        // is computed with the parry3d walls.)
        let outer = half + WALL_THICKNESS_M;
        sc.corners.clear();
        sc.reach.clear();
        sc.hull.clear();
        for (i, seg) in segments.iter().enumerate() {
            let (vin, vout, excess) = prism_lanes(geom, i, outer, 0.0);
            let gap = (vout - vin).dot(V3::splat(seg.dir));
            // `!(gap > 0)`: also rejects a NaN gap.
            if !gap.gt(F4::splat(0.0)).all() {
                return Err(Reject::Short { i });
            }
            let x = excess.0.iter().fold(0.0, |m, &e| fmax(m, e));
            let r = (2.0 * outer * outer + x * x).sqrt();
            sc.reach.push(r * (1.0 + 1e-9) + 1e-9);
            sc.corners.push((vin, vout));
            // The wall solid's bounding sphere: the corners' centroid and the largest distance
            // of a corner from it (the root of the largest squared one: `sqrt` is correctly
            // rounded and monotonic).
            let sum = vin + vout;
            let c = Vec3::new(hsum(sum.x), hsum(sum.y), hsum(sum.z)) * (1.0 / 8.0);
            let cc = V3::splat(c);
            let r2 = (vin - cc).norm2().fmax((vout - cc).norm2());
            sc.hull
                .push((c, r2.0.iter().fold(0.0, |m, &e| fmax(m, e)).sqrt()));
        }
        let wall_reach = &sc.reach;
        sc.reach4.clear();
        sc.reach4.extend(
            (0..nb)
                .map(|b| F4::from_fn(|k| wall_reach.get(LANES * b + k).map_or(f64::NAN, |&r| r))),
        );
        let reach4 = &sc.reach4;
        let hull = &sc.hull;
        sphere_blocks(&mut sc.hull4, nseg, |i| hull[i]);
        // (c) free space of each segment (open ends extended) stays off non-adjacent walls.
        // A pair whose bounding spheres are apart skips the separating-axis test with the
        // test's own answer (disjoint bounds are separated, by far more than rounding): the
        // wall solids' spheres, free space i's radius grown by E at an open end (free space i
        // lies inside wall solid i but for the extension). A polytope is built only when a
        // pair needs it.
        sc.solid.clear();
        sc.solid.resize_with(nseg, || None);
        let (solid, corners, hull4) = (&mut sc.solid, &sc.corners, &sc.hull4);
        for (i, &(ci, ri)) in hull.iter().enumerate() {
            let end_ext = if i == 0 || i + 1 == nseg { ext } else { 0.0 };
            let mut free_i: Option<Poly> = None;
            for jb in 0..nb {
                let mut m = near(i, (ci, ri + end_ext), hull4, jb, F4::splat(0.0));
                while m != 0 {
                    let j = LANES * jb + m.trailing_zeros() as usize;
                    m &= m - 1;
                    let fp = free_i.get_or_insert_with(|| poly(geom, i, half, ext));
                    let sp = solid[j]
                        .get_or_insert_with(|| poly_of(&geom[j], corners[j].0, corners[j].1));
                    if !sat_separated(fp, sp) {
                        return Err(Reject::Touch { i, j });
                    }
                }
            }
        }
        // Every field of every block is set below (the old duct's blocks are overwritten).
        duct.lanes.resize(nb, GeomLanes::EMPTY);
        let axes = duct.plane.is_none();
        for ((b, &rb), g) in reach4.iter().enumerate().zip(duct.lanes.iter_mut()) {
            g.fill(geom, b, axes);
            // Segment i's slab region within the cross-section lies within `wall_reach[i]`
            // (+ E at an open end) of its centerline segment (see (b)), so within
            // that much of the farther segment end from any centre.
            let segs = LANES * b..(LANES * (b + 1)).min(nseg);
            let (a, z) = (segments[segs.start].start, segments[segs.end - 1].end);
            let c = V3::splat((a + z) * 0.5);
            // The ends as the generator computed them (`end = start + dir·len`).
            let e = g.s + g.d.scale(g.len);
            let far = (g.s - c).norm().fmax((e - c).norm());
            let open = F4::from_fn(|k| {
                let i = LANES * b + k;
                if i == 0 || i + 1 == nseg {
                    ext
                } else {
                    0.0
                }
            });
            let r4 = far + rb + open;
            let r = r4.0[..segs.len()].iter().fold(0.0, |m: f64, &x| m.max(x));
            // Rounding of `r` is ≪ this slack.
            let cc = c.lane(0);
            g.bound = [cc.x, cc.y, cc.z, r * (1.0 + 1e-12) + BOUND_SLACK_M];
        }
        // Each block's `rest`: with two blocks the other's sphere; with more, one around the
        // others' spheres (centred on the mean of their centres; the slack covers rounding).
        let blocks = &mut duct.lanes;
        let nbk = blocks.len();
        for b in 0..nbk {
            blocks[b].rest = match nbk {
                1 => [0.0; 4],
                2 => blocks[1 - b].bound,
                _ => {
                    let others = || (0..nbk).filter(move |&o| o != b);
                    let at = |o: usize| {
                        let [x, y, z, r] = blocks[o].bound;
                        (Vec3::new(x, y, z), r)
                    };
                    let c =
                        others().fold(Vec3::ZERO, |a, o| a + at(o).0) * (1.0 / (nbk - 1) as f64);
                    let r = others().fold(0.0, |m: f64, o| {
                        let (co, ro) = at(o);
                        m.max((co - c).norm() + ro)
                    });
                    [c.x, c.y, c.z, r * (1.0 + 1e-12) + BOUND_SLACK_M]
                }
            };
        }
        Ok(())
    }

    /// Prefetches the query data (the probe blocks) into cache: a hint, no effect on any
    /// result.
    #[inline]
    pub fn prefetch(&self) {
        let (p, n) = self.query_data();
        prefetch_lines(p, n);
    }

    /// Address and size in bytes of the data a step reads (the probe, the target's frame and
    /// waypoint: all in one array), for prefetch hints.
    #[inline]
    pub fn query_data(&self) -> (*const u8, usize) {
        (
            self.lanes.as_ptr() as *const u8,
            std::mem::size_of_val(&self.lanes[..]),
        )
    }

    /// Calls `f(address, bytes)` for each of this duct's heap arrays a step or a reset
    /// touches (for memory hints).
    pub(crate) fn memory(&self, f: &mut dyn FnMut(*const u8, usize)) {
        f(
            self.lanes.as_ptr() as *const u8,
            std::mem::size_of_val(&self.lanes[..]),
        );
        f(
            self.turns.as_ptr() as *const u8,
            std::mem::size_of_val(&self.turns[..]),
        );
    }

    /// The per-segment structs, built from the lanes on first use: the same bits as the
    /// generator's (the lanes are copies of them; `end = start + dir·len` is the generator's
    /// own formula).
    fn aos(&self) -> &Aos {
        self.aos.get_or_init(|| {
            let geom: Vec<Geom> = (0..self.nseg)
                .map(|i| {
                    let (g, k) = self.lane_of(i);
                    let m_in = if k == 0 {
                        Vec3::from_array(g.m_in0)
                    } else {
                        g.m_out.lane(k - 1)
                    };
                    Geom {
                        s: g.s.lane(k),
                        d: g.d.lane(k),
                        u: self.axes(g).0.lane(k),
                        w: self.axes(g).1.lane(k),
                        m_in,
                        m_out: g.m_out.lane(k),
                        c_out: g.c_out.0[k],
                        len: g.len.0[k],
                        arc0: g.arc0.0[k],
                    }
                })
                .collect();
            let segments: Vec<Segment> = (0..self.nseg).map(|i| self.segment(i)).collect();
            let waypoints = segments.iter().map(|s| s.end).collect();
            Aos {
                segments,
                geom,
                waypoints,
            }
        })
    }

    /// Block and lane of segment `i` in `lanes`.
    #[inline(always)]
    fn lane_of(&self, i: usize) -> (&GeomLanes, usize) {
        assert!(i < self.nseg, "segment {i} out of range");
        (&self.lanes[i / LANES], i % LANES)
    }

    /// Segment `i`'s frame `(start, dir, u, w)` (the [`Segment`] fields, read from the
    /// step-query data so a step touches one array).
    #[inline]
    pub fn frame(&self, i: usize) -> (Vec3, Vec3, Vec3, Vec3) {
        let (g, k) = self.lane_of(i);
        let (u, w) = self.axes(g);
        (g.s.lane(k), g.d.lane(k), u.lane(k), w.lane(k))
    }

    /// Segment `i`'s unit direction (its frame's second member).
    #[inline]
    pub fn direction(&self, i: usize) -> Vec3 {
        let (g, k) = self.lane_of(i);
        g.d.lane(k)
    }

    /// The cross-section axes `(u, w)` of block `g`: stored, or for a planar duct the
    /// generator's `w = n`, `u = n × d` (the same bits).
    #[inline(always)]
    fn axes(&self, g: &GeomLanes) -> (V3, V3) {
        match self.plane {
            Some(n) => planar_axes(V3::splat(n), g),
            None => (g.u, g.w),
        }
    }

    /// Waypoint `i` (`waypoints()[i]`, from the step-query data).
    #[inline]
    pub fn waypoint(&self, i: usize) -> Vec3 {
        // The generator's `end = start + dir·len`, recomputed: the same bits.
        let (g, k) = self.lane_of(i);
        g.s.lane(k) + g.d.lane(k) * g.len.0[k]
    }

    /// Number of segments (= waypoints).
    #[inline]
    pub fn num_segments(&self) -> usize {
        self.nseg
    }

    /// Side of the square cross-section R_d, m.
    #[inline]
    pub fn side_m(&self) -> f64 {
        self.side_m
    }

    /// The segments, in order from the entrance (built from the query data on first use).
    #[inline]
    pub fn segments(&self) -> &[Segment] {
        &self.aos().segments
    }

    /// Segment `i` (`segments()[i]`, from the step-query data without building the others).
    pub fn segment(&self, i: usize) -> Segment {
        let (g, k) = self.lane_of(i);
        let (start, dir, len) = (g.s.lane(k), g.d.lane(k), g.len.0[k]);
        let (u, w) = self.axes(g);
        Segment {
            start,
            end: start + dir * len,
            dir,
            u: u.lane(k),
            w: w.lane(k),
            length_m: len,
            turn_rad: self.turns[i],
            arc_start_m: g.arc0.0[k],
        }
    }

    /// The waypoints (segment ends on the centerline), world frame, m (built with
    /// [`segments`](Self::segments)).
    #[inline]
    pub fn waypoints(&self) -> &[Vec3] {
        &self.aos().waypoints
    }

    /// Total centerline length, m.
    pub fn length_m(&self) -> f64 {
        let s = self.segment(self.nseg - 1);
        s.arc_start_m + s.length_m
    }

    /// Attempts rejected before this duct was accepted.
    #[inline]
    pub fn redraws(&self) -> u32 {
        self.redraws
    }

    /// The centerline point at arc length `arc_m` (clamped to the duct) and its segment.
    pub fn centerline_point(&self, arc_m: f64) -> (Vec3, usize) {
        let arc = arc_m.clamp(0.0, self.length_m());
        let segments = self.segments();
        let mut i = 0;
        while i + 1 < segments.len() && arc > segments[i + 1].arc_start_m {
            i += 1;
        }
        let s = &segments[i];
        let t = (arc - s.arc_start_m).clamp(0.0, s.length_m);
        (s.start + s.dir * t, i)
    }

    /// Entry and exit mitre-plane unit normals of segment `i` (forward-pointing; the entry
    /// plane passes through `start`, the exit plane through `end`; the duct's ends use `dir`).
    pub fn mitre_normals(&self, i: usize) -> (Vec3, Vec3) {
        let g = &self.aos().geom[i];
        (g.m_in, g.m_out)
    }

    /// The 8 corners of segment `i`'s prism with half-width `half_m`: indices 0..4 on the entry
    /// plane, 4..8 on the exit plane, corner `k` at `(±u, ±w)` = `[(+,+), (−,+), (−,−), (+,−)]`.
    /// `ext_m` moves the duct's open ends outward (0 for the real prism). Corner `k` of segment
    /// `i`'s exit equals corner `k` of segment `i + 1`'s entry (watertight mitre).
    pub fn prism_vertices(&self, i: usize, half_m: f64, ext_m: f64) -> [Vec3; 8] {
        let (vin, vout, _) = prism_lanes(&self.aos().geom, i, half_m, ext_m);
        std::array::from_fn(|k| if k < 4 { vin.lane(k) } else { vout.lane(k - 4) })
    }

    /// Closest point of the centerline to `p` (allocation-free; O(N_s), no divisions).
    #[inline]
    pub fn closest_centerline(&self, p: Vec3) -> ClosestPoint {
        let mut best = f64::INFINITY;
        let mut bi = 0usize;
        let mut bt = 0.0;
        for (i, g) in self.aos().geom.iter().enumerate() {
            let (d2, t) = centerline_candidate(g, p - g.s);
            // selects, not a branch (the winner is data-dependent)
            let better = d2 < best;
            best = if better { d2 } else { best };
            bi = if better { i } else { bi };
            bt = if better { t } else { bt };
        }
        self.closest_point(bi, bt, best)
    }

    /// The [`ClosestPoint`] on segment `i` at `t` along it, squared distance `d2`.
    #[inline(always)]
    fn closest_point(&self, i: usize, t: f64, d2: f64) -> ClosestPoint {
        let g = &self.aos().geom[i];
        ClosestPoint {
            point: g.s + g.d * t,
            distance: d2.sqrt(),
            arc_m: g.arc0 + t,
            segment: i,
        }
    }

    /// Segment `i`'s term of [`signed_distance`](Self::signed_distance) at `r = p − s_i`
    /// (−∞ outside its slab) and whether `p` is inside its real prism (as [`locate`](Self::locate) tests it).
    #[inline(always)]
    fn slab_term(&self, i: usize, g: &Geom, r: Vec3) -> (f64, bool) {
        let (ext_in, ext_out, cap_in, cap_out) = end_terms(i, self.nseg, self.ext);
        let a = r.dot(g.u).abs();
        let b = r.dot(g.w).abs();
        let f_in = r.dot(g.m_in);
        let f_out = r.dot(g.m_out) - g.c_out;
        let lat0 = self.half - fmax(a, b);
        let lat = fmin(fmin(lat0, f_in + cap_in), cap_out - f_out);
        let in_slab = (f_in + ext_in >= 0.0) & (f_out <= ext_out);
        let inside = (lat0 >= 0.0) & (f_in >= 0.0) & (f_out <= 0.0);
        (if in_slab { lat } else { f64::NEG_INFINITY }, inside)
    }

    /// [`closest_centerline`](Self::closest_centerline), [`signed_distance`](Self::signed_distance)
    /// and whether [`locate`](Self::locate) says `BeforeEntrance`, in one pass over the
    /// segments (each dot product computed once, in the same expression as the single
    /// queries, so each result is theirs bit for bit). `p` must be finite (for a non-finite
    /// point `before_entrance` may differ from `locate`'s answer).
    #[inline]
    pub fn probe(&self, p: Vec3) -> Probe {
        self.probe_near(p, 0)
    }

    /// [`probe`](Self::probe) with a guess of the segment `p` is in or near (the env's target
    /// segment): the same result for any guess (a guess out of range counts as 0); a good one
    /// lets the probe skip, by their bounding spheres, blocks of segments that cannot hold the
    /// closest point nor the largest slab term, so a step reads less of the duct.
    #[inline]
    pub fn probe_near(&self, p: Vec3, segment: usize) -> Probe {
        // Moderate points (every product and sum below finite, no NaN) take the lanes: there
        // the per-segment values are the sequential loop's, the maximum of the slab terms does
        // not depend on the order (no NaN, no −0), and the closest segment is the first of the
        // smallest squared distances, as the loop picks it.
        const MODERATE_M: f64 = 1e100;
        if p.x.abs() < MODERATE_M && p.y.abs() < MODERATE_M && p.z.abs() < MODERATE_M {
            let b = segment / LANES;
            let first = if b < self.lanes.len() { b } else { 0 };
            // One copy of the loop per way to get the axes (no per-block choice).
            match self.plane {
                Some(n) => {
                    let w = V3::splat(n);
                    self.probe_lanes(p, first, |g| planar_axes(w, g))
                }
                None => self.probe_lanes(p, first, |g| (g.u, g.w)),
            }
        } else {
            self.probe_seq(p)
        }
    }

    /// [`probe`](Self::probe), four segments at a time.
    #[inline(always)]
    fn probe_lanes(&self, p: Vec3, first: usize, axes: impl Fn(&GeomLanes) -> (V3, V3)) -> Probe {
        let n = self.nseg;
        let sp = F4::splat;
        let pv = V3::splat(p);
        let (inf, ninf, zero) = (sp(f64::INFINITY), sp(f64::NEG_INFINITY), sp(0.0));
        let (half, ext) = (sp(self.half), sp(self.ext));
        let mut acc = ProbeLanes {
            best: inf,
            bt: zero,
            bi: zero,
            sd: ninf,
            inside: M4::from_bools([false; LANES]),
        };
        // Indices as f64 through u32 (one conversion instruction; n ≤ 64).
        let (zero_i, last_i, n_f) = (zero, sp((n - 1) as u32 as f64), sp(n as u32 as f64));
        let visit = |acc: &mut ProbeLanes, b: usize| {
            let g = &self.lanes[b];
            let idx = F4([0.0, 1.0, 2.0, 3.0]) + sp((LANES * b) as u32 as f64);
            let valid = idx.lt(n_f);
            let first = idx.le(zero_i);
            let last = idx.ge(last_i);
            let r = pv - g.s;
            // centerline_candidate
            let t = r.dot(g.d).fmax(zero).fmin(g.len);
            let q = r - g.d.scale(t);
            let d2 = F4::select(valid, q.norm2(), inf);
            // Equal distances: the lower index (blocks may come in any order).
            let better = d2.lt(acc.best).or(d2.le(acc.best).and(idx.lt(acc.bi)));
            acc.best = F4::select(better, d2, acc.best);
            acc.bt = F4::select(better, t, acc.bt);
            acc.bi = F4::select(better, idx, acc.bi);
            // slab_term
            let (ext_in, ext_out) = (F4::select(first, ext, zero), F4::select(last, ext, zero));
            let (cap_in, cap_out) = (F4::select(first, ext, inf), F4::select(last, ext, inf));
            let (gu, gw) = axes(g);
            let a = r.dot(gu).abs();
            let bb = r.dot(gw).abs();
            let f_in = r.dot(g.m_in());
            let f_out = r.dot(g.m_out) - g.c_out;
            let lat0 = half - a.fmax(bb);
            let lat = lat0.fmin(f_in + cap_in).fmin(cap_out - f_out);
            let in_slab = (f_in + ext_in).ge(zero).and(f_out.le(ext_out));
            let inside_i = lat0.ge(zero).and(f_in.ge(zero)).and(f_out.le(zero));
            acc.sd = acc.sd.fmax(F4::select(in_slab, lat, ninf));
            acc.inside = acc.inside.or(inside_i);
        };
        // Skip segments whose sphere is clear of `p` by more than the closest point found so
        // far (so none of them can be closer, ties included) while `p` is inside the free
        // space (so their slab terms, all < 0, cannot be the largest, and `p` is in none of
        // their prisms).
        let clear_of = |acc: &ProbeLanes, [cx, cy, cz, rb]: [f64; 4]| {
            let sd = &acc.sd.0;
            let sd_now = fmax(fmax(sd[0], sd[1]), fmax(sd[2], sd[3]));
            let best = &acc.best.0;
            let best_now = fmin(fmin(best[0], best[1]), fmin(best[2], best[3]));
            let clear = (p - Vec3::new(cx, cy, cz)).norm() - rb - BOUND_SLACK_M;
            sd_now > 0.0 && clear > 0.0 && clear * clear > best_now
        };
        // The hinted block first; then, unless its `rest` clears them all, the others in
        // order (with two blocks `rest` is the other's own sphere: no second test).
        visit(&mut acc, first);
        let nbk = self.lanes.len();
        if nbk > 1 && !clear_of(&acc, self.lanes[first].rest) {
            for b in 0..nbk {
                if b == first || (nbk > 2 && clear_of(&acc, self.lanes[b].bound)) {
                    continue;
                }
                visit(&mut acc, b);
            }
        }
        let ProbeLanes {
            best,
            bt,
            bi,
            sd,
            inside,
        } = acc;
        // The first of the smallest: lanes hold disjoint index sets, each its own first.
        let mut k_best = 0;
        for k in 1..LANES {
            let (d, e) = (best.0[k], best.0[k_best]);
            if d < e || (d == e && bi.0[k] < bi.0[k_best]) {
                k_best = k;
            }
        }
        let (best, bi, bt) = if best.0[k_best] < f64::INFINITY {
            (best.0[k_best], bi.0[k_best] as u32 as usize, bt.0[k_best])
        } else {
            (f64::INFINITY, 0, 0.0)
        };
        let sd = fmax(fmax(sd.0[0], sd.0[1]), fmax(sd.0[2], sd.0[3]));
        let inside = inside.any();
        let (g, k) = self.lane_of(bi);
        let closest = ClosestPoint {
            point: g.s.lane(k) + g.d.lane(k) * bt,
            distance: best.sqrt(),
            arc_m: g.arc0.0[k] + bt,
            segment: bi,
        };
        self.probe_result(p, closest, sd, inside)
    }

    /// [`probe`](Self::probe), one segment after the other (any point).
    fn probe_seq(&self, p: Vec3) -> Probe {
        let mut best = f64::INFINITY;
        let mut bi = 0usize;
        let mut bt = 0.0;
        let mut sd = f64::NEG_INFINITY;
        let mut inside = false;
        for (i, g) in self.aos().geom.iter().enumerate() {
            let r = p - g.s;
            let (d2, t) = centerline_candidate(g, r);
            let better = d2 < best;
            best = if better { d2 } else { best };
            bi = if better { i } else { bi };
            bt = if better { t } else { bt };
            let (v, inside_i) = self.slab_term(i, g, r);
            sd = fmax(sd, v);
            inside |= inside_i;
        }
        let closest = self.closest_point(bi, bt, best);
        self.probe_result(p, closest, sd, inside)
    }

    /// The probe at `p` from the closest point, the largest slab term `sd` and whether `p` is
    /// in some prism: the signed distance's fallback and the entrance test.
    #[inline(always)]
    fn probe_result(&self, p: Vec3, closest: ClosestPoint, sd: f64, inside: bool) -> Probe {
        let signed_distance = if sd == f64::NEG_INFINITY {
            -closest.distance - f64::MIN_POSITIVE
        } else {
            sd
        };
        let before_entrance = !inside && {
            let (s, d, u, w) = self.frame(0);
            let r = p - s;
            let f = r.dot(d);
            self.half - r.dot(u).abs().max(r.dot(w).abs()) >= 0.0 && f < 0.0 && f >= -self.ext
        };
        Probe {
            closest,
            signed_distance,
            before_entrance,
        }
    }

    /// Signed distance of `p` to the walls, m: positive inside the free space (a lower bound
    /// of the Euclidean distance to the walls, exact in straight parts; the open ends count as
    /// free for `E = side_m` beyond them, with a virtual cap there), negative outside (the
    /// cross-section overshoot of the nearest slab; not a metric distance). Allocation-free,
    /// branch-free per segment.
    #[inline]
    pub fn signed_distance(&self, p: Vec3) -> f64 {
        let mut best = f64::NEG_INFINITY;
        for (i, g) in self.aos().geom.iter().enumerate() {
            best = fmax(best, self.slab_term(i, g, p - g.s).0);
        }
        if best == f64::NEG_INFINITY {
            // In no slab at all (far from the duct): outside.
            -self.closest_centerline(p).distance - f64::MIN_POSITIVE
        } else {
            best
        }
    }

    /// Signed distance of a sphere (centre `c`, radius `radius_m`) to the walls:
    /// `signed_distance(c) − radius_m`; positive means the sphere is entirely in free space.
    #[inline]
    pub fn sphere_signed_distance(&self, c: Vec3, radius_m: f64) -> f64 {
        self.signed_distance(c) - radius_m
    }

    /// Where `p` is: inside a segment's prism, left through the entrance or the exit, or
    /// outside (in a wall). Points on a shared face belong to the lower segment. A point that
    /// moves continuously out of an open end (steps < `E`) is seen as `BeforeEntrance` or
    /// `PastExit` first; generation keeps these end regions off the other segments' walls.
    #[inline]
    pub fn locate(&self, p: Vec3) -> Location {
        for (i, g) in self.aos().geom.iter().enumerate() {
            let r = p - g.s;
            let lat = self.half - r.dot(g.u).abs().max(r.dot(g.w).abs());
            let f_in = r.dot(g.m_in);
            let f_out = r.dot(g.m_out) - g.c_out;
            if (lat >= 0.0) & (f_in >= 0.0) & (f_out <= 0.0) {
                return Location::Inside { segment: i };
            }
        }
        let first = &self.aos().geom[0];
        let r = p - first.s;
        let f = r.dot(first.d);
        if self.half - r.dot(first.u).abs().max(r.dot(first.w).abs()) >= 0.0
            && f < 0.0
            && f >= -self.ext
        {
            return Location::BeforeEntrance;
        }
        let last = self.aos().geom.last().expect("at least one segment");
        let r = p - last.s;
        let f = r.dot(last.m_out) - last.c_out;
        if self.half - r.dot(last.u).abs().max(r.dot(last.w).abs()) >= 0.0
            && f > 0.0
            && f <= self.ext
        {
            return Location::PastExit;
        }
        Location::Outside
    }

    /// True when `p` is inside the free space (the union of the real prisms, ends not extended).
    #[inline]
    pub fn contains(&self, p: Vec3) -> bool {
        matches!(self.locate(p), Location::Inside { .. })
    }

    /// The duct as a Wavefront OBJ: the wall faces (4 quads per segment, vertices shared at the
    /// mitred joints) and the centerline as a polyline. `header` lines are written as comments.
    pub fn to_obj(&self, header: &[String]) -> String {
        use std::fmt::Write;
        let mut o = String::new();
        for h in header {
            let _ = writeln!(o, "# {h}");
        }
        o.push_str("o duct_walls\n");
        let segments = self.segments();
        let nseg = segments.len();
        let vtx = |o: &mut String, p: Vec3| {
            let _ = writeln!(o, "v {} {} {}", f(p.x), f(p.y), f(p.z));
        };
        for i in 0..nseg {
            let v = self.prism_vertices(i, self.half, 0.0);
            for &p in &v[..4] {
                vtx(&mut o, p);
            }
            if i + 1 == nseg {
                for &p in &v[4..] {
                    vtx(&mut o, p);
                }
            }
        }
        for i in 0..nseg {
            let a = 4 * i + 1; // 1-based: entry corners a..a+4, exit corners a+4..a+8
            for k in 0..4 {
                let k1 = (k + 1) % 4;
                let _ = writeln!(o, "f {} {} {} {}", a + k, a + 4 + k, a + 4 + k1, a + k1);
            }
        }
        o.push_str("o centerline\n");
        let base = 4 * (nseg + 1);
        vtx(&mut o, segments[0].start);
        for s in segments {
            vtx(&mut o, s.end);
        }
        o.push('l');
        for k in 0..=nseg {
            let _ = write!(o, " {}", base + 1 + k);
        }
        o.push('\n');
        o
    }
}

/// Prefetches the cache lines of an object of `len` bytes at `p`, for a `len` known when
/// compiling: a fixed count of prefetches, no loop (the last may be the line after the
/// object's). A hint; never faults.
#[inline(always)]
pub(crate) fn prefetch_span(p: *const u8, len: usize) {
    let start = (p as usize & !63) as *const u8;
    // Lines an object of `len` bytes can touch, whatever its alignment.
    for line in 0..(len.max(1) - 1) / 64 + 2 {
        prefetch_line(start.wrapping_add(64 * line));
    }
}

/// Prefetches the cache lines of `len` bytes from `p` (a hint; never faults).
#[inline(always)]
pub(crate) fn prefetch_lines(p: *const u8, len: usize) {
    let start = p as usize & !63;
    let end = p as usize + len;
    let mut a = start;
    while a < end {
        prefetch_line(a as *const u8);
        a += 64;
    }
}

/// Asks the CPU to bring the cache line at `p` closer (no effect on results; nothing on
/// targets other than x86_64).
#[inline(always)]
pub(crate) fn prefetch_line(p: *const u8) {
    #[cfg(target_arch = "x86_64")]
    // SAFETY: prefetch never faults, whatever the address.
    unsafe {
        std::arch::x86_64::_mm_prefetch::<{ std::arch::x86_64::_MM_HINT_T0 }>(p as *const i8)
    };
    #[cfg(not(target_arch = "x86_64"))]
    let _ = p;
}

/// `out` = the spheres `f(i)` (centre, radius) of `n` items as blocks of four, NaN past the last.
fn sphere_blocks(out: &mut Vec<(V3, F4)>, n: usize, f: impl Fn(usize) -> (Vec3, f64)) {
    out.clear();
    for b in 0..n.div_ceil(LANES) {
        let nan = F4::splat(f64::NAN);
        let (mut c, mut r) = (
            V3 {
                x: nan,
                y: nan,
                z: nan,
            },
            nan,
        );
        for k in 0..(n - LANES * b).min(LANES) {
            let (p, x) = f(LANES * b + k);
            (c.x.0[k], c.y.0[k], c.z.0[k], r.0[k]) = (p.x, p.y, p.z, x);
        }
        out.push((c, r));
    }
}

/// A planar block's cross-section axes `(u, w) = (n × d, n)` from the plane normal in lanes
/// (`w`): the generator's formulas, so the same bits as the segments it drew.
#[inline(always)]
fn planar_axes(w: V3, g: &GeomLanes) -> (V3, V3) {
    (w.cross(g.d), w)
}

/// The sum of the four lanes, `(x0 + x1) + (x2 + x3)`.
#[inline(always)]
fn hsum(x: F4) -> f64 {
    (x.0[0] + x.0[1]) + (x.0[2] + x.0[3])
}

/// `max` as one compare-and-select (`maxsd`); NaN handling is not needed on these paths.
#[inline(always)]
fn fmax(a: f64, b: f64) -> f64 {
    if a > b {
        a
    } else {
        b
    }
}

/// `min` as one compare-and-select (`minsd`).
#[inline(always)]
fn fmin(a: f64, b: f64) -> f64 {
    if a < b {
        a
    } else {
        b
    }
}

/// Fixed float format of OBJ/SVG coordinates: 6 decimals.
fn f(x: f64) -> String {
    crate::base::io::f6(x)
}

/// Draws one attempt's segments (see the module docs for the order of draws).
fn draw(spec: &DuctSpec, rng: &mut Stream, n: Vec3, d0: Vec3, out: &mut Vec<Segment>) {
    let max = spec.max_turn_deg * (core::f64::consts::PI / 180.0);
    let [lo, hi] = spec.segment_length_m;
    let mut d = d0;
    let mut w = n;
    let mut u = w.cross(d);
    let mut start = Vec3::ZERO;
    let mut arc = 0.0;
    out.clear();
    for i in 0..spec.segments {
        let mut turn = 0.0;
        if i > 0 {
            let k = match spec.axis {
                TurnAxis::Plane => n,
                TurnAxis::Random => {
                    let phi = core::f64::consts::TAU * rng.uniform();
                    (u * libm::cos(phi) + w * libm::sin(phi)).normalize()
                }
            };
            turn = loop {
                let t = max * (2.0 * rng.uniform() - 1.0);
                if t > -max && t < max {
                    break t;
                }
            };
            // `libm::sincos` returns `libm::sin`'s and `libm::cos`'s values (same reduction
            // and kernels; tested), so this is Rodrigues' `rotate_about` bit for bit.
            let (s, c) = libm::sincos(turn);
            let d1 = d.rotate_about_sc(k, s, c);
            match spec.axis {
                TurnAxis::Plane => {
                    // Re-project so planar ducts stay in their plane to rounding.
                    d = (d1 - n * d1.dot(n)).normalize();
                    w = n;
                    u = w.cross(d);
                }
                TurnAxis::Random => {
                    let u1 = u.rotate_about_sc(k, s, c);
                    d = d1.normalize();
                    u = (u1 - d * u1.dot(d)).normalize();
                    w = d.cross(u);
                }
            }
        }
        let len = rng.range(lo, hi);
        let end = start + d * len;
        out.push(Segment {
            start,
            end,
            dir: d,
            u,
            w,
            length_m: len,
            turn_rad: turn,
            arc_start_m: arc,
        });
        start = end;
        arc += len;
    }
}

/// Euclidean distance from `p` to segment `[a, b]`.
pub(crate) fn point_segment_distance(p: Vec3, a: Vec3, b: Vec3) -> f64 {
    point_segment_distance2(p, a, b).sqrt()
}

/// Squared Euclidean distance from `p` to segment `[a, b]` (its root is
/// [`point_segment_distance`], bit for bit).
pub(crate) fn point_segment_distance2(p: Vec3, a: Vec3, b: Vec3) -> f64 {
    let ab = b - a;
    let l2 = ab.norm2();
    let t = if l2 > 0.0 {
        ((p - a).dot(ab) / l2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (p - (a + ab * t)).norm2()
}

/// Euclidean distance between segments `[p1, q1]` and `[p2, q2]` (Ericson, RTCD §5.1.9).
pub fn segment_distance(p1: Vec3, q1: Vec3, p2: Vec3, q2: Vec3) -> f64 {
    let d1 = q1 - p1;
    let d2 = q2 - p2;
    let r = p1 - p2;
    let a = d1.norm2();
    let e = d2.norm2();
    let f = d2.dot(r);
    let eps = 1e-300;
    let (s, t);
    if a <= eps && e <= eps {
        return r.norm();
    }
    if a <= eps {
        s = 0.0;
        t = (f / e).clamp(0.0, 1.0);
    } else {
        let c = d1.dot(r);
        if e <= eps {
            t = 0.0;
            s = (-c / a).clamp(0.0, 1.0);
        } else {
            let b = d1.dot(d2);
            let denom = a * e - b * b;
            let mut s0 = if denom > 0.0 {
                ((b * f - c * e) / denom).clamp(0.0, 1.0)
            } else {
                0.0
            };
            let mut t0 = (b * s0 + f) / e;
            if t0 < 0.0 {
                t0 = 0.0;
                s0 = (-c / a).clamp(0.0, 1.0);
            } else if t0 > 1.0 {
                t0 = 1.0;
                s0 = ((b - c) / a).clamp(0.0, 1.0);
            }
            s = s0;
            t = t0;
        }
    }
    ((p1 + d1 * s) - (p2 + d2 * t)).norm()
}

/// [`Duct::prism_vertices`] as lanes, corner k in lane k: the entry
/// corners, the exit corners and the corners' axial positions
/// `max(−t_in, t_out, 0)` beyond the segment's ends (m). Each lane is the scalar formula's
/// operations in its order, so the vertices are the same bits.
#[inline]
fn prism_lanes(geom: &[Geom], i: usize, half_m: f64, ext_m: f64) -> (V3, V3, F4) {
    const SIGNS: [(f64, f64); 4] = [(1.0, 1.0), (-1.0, 1.0), (-1.0, -1.0), (1.0, -1.0)];
    let g = &geom[i];
    let nseg = geom.len();
    let e = g.s + g.d * g.len;
    let ein = if i == 0 { ext_m } else { 0.0 };
    let eout = if i + 1 == nseg { ext_m } else { 0.0 };
    let off = V3::splat(g.u).scale(F4::from_fn(|k| SIGNS[k].0 * half_m))
        + V3::splat(g.w).scale(F4::from_fn(|k| SIGNS[k].1 * half_m));
    let t_in = -off.dot(V3::splat(g.m_in)) / F4::splat(g.d.dot(g.m_in)) - F4::splat(ein);
    let t_out = -off.dot(V3::splat(g.m_out)) / F4::splat(g.d.dot(g.m_out)) + F4::splat(eout);
    let d = V3::splat(g.d);
    let vin = V3::splat(g.s) + off + d.scale(t_in);
    let vout = V3::splat(e) + off + d.scale(t_out);
    let excess = (-t_in).fmax(t_out).fmax(F4::splat(0.0));
    (vin, vout, excess)
}

/// Segment `i`'s prism as a polytope (half-width `half_m`, open ends extended by `ext_m`).
fn poly(geom: &[Geom], i: usize, half_m: f64, ext_m: f64) -> Poly {
    let (vin, vout, _) = prism_lanes(geom, i, half_m, ext_m);
    poly_of(&geom[i], vin, vout)
}

/// The polytope of segment `g` with corners `vin`, `vout` (from [`prism_lanes`]).
fn poly_of(g: &Geom, vin: V3, vout: V3) -> Poly {
    Poly {
        v: std::array::from_fn(|k| if k < 4 { vin.lane(k) } else { vout.lane(k - 4) }),
        n: [g.u, g.w, g.m_in, g.m_out],
        e: [
            g.d,
            g.m_in.cross(g.u),
            g.m_in.cross(g.w),
            g.m_out.cross(g.u),
            g.m_out.cross(g.w),
        ],
    }
}

/// Separating-axis test of two convex polytopes (face normals and edge cross products).
/// True when some tested axis separates them with a positive gap (then they are disjoint).
fn sat_separated(a: &Poly, b: &Poly) -> bool {
    let gap = |axis: Vec3| -> f64 {
        let (mut amin, mut amax, mut bmin, mut bmax) = (
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
        );
        for p in &a.v {
            let x = p.dot(axis);
            amin = amin.min(x);
            amax = amax.max(x);
        }
        for p in &b.v {
            let x = p.dot(axis);
            bmin = bmin.min(x);
            bmax = bmax.max(x);
        }
        (bmin - amax).max(amin - bmax)
    };
    let test = |axis: Vec3| -> bool {
        let n2 = axis.norm2();
        n2 > 1e-18 && gap(axis * (1.0 / n2.sqrt())) > 0.0
    };
    if a.n.iter().chain(b.n.iter()).any(|&n| test(n)) {
        return true;
    }
    a.e.iter()
        .any(|&ea| b.e.iter().any(|&eb| test(ea.cross(eb))))
}

/// One segment in a [`DuctRecord`] (world frame, z up, metres).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SegmentRecord {
    /// Start point on the centerline, m.
    pub start: [f64; 3],
    /// End point on the centerline (waypoint), m.
    pub end: [f64; 3],
    /// Unit direction.
    pub dir: [f64; 3],
    /// Unit cross-section axis u.
    pub u: [f64; 3],
    /// Unit cross-section axis w = dir × u.
    pub w: [f64; 3],
    /// Length, m.
    pub length_m: f64,
    /// Turn from the previous segment, degrees (0 for the first).
    pub turn_deg: f64,
}

/// The JSON export of one duct (`ductbench duct --format json`; `ductbench fly` writes lists).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DuctRecord {
    /// Crate version that produced it.
    pub crate_version: String,
    /// Content hash of the spec ([`crate::experiment::spec::Spec::hash`]).
    pub spec_hash: String,
    /// Master seed.
    pub seed: u64,
    /// Duct index (env index of `stream(seed, DuctGen, index, 0)`).
    pub index: u32,
    /// Side of the square cross-section R_d, m.
    pub side_m: f64,
    /// Wall thickness of the exact-collision wall solids, m.
    pub wall_thickness_m: f64,
    /// Attempts rejected before this duct.
    pub redraws: u32,
    /// Centerline length, m.
    pub length_m: f64,
    /// The segments, from the entrance.
    pub segments: Vec<SegmentRecord>,
    /// Waypoints (segment ends), m.
    pub waypoints: Vec<[f64; 3]>,
}

/// `[x, y, z]` with `-0.0` written as `0.0` (`x + 0.0`), so the JSON shows no negative zeros.
fn arr(v: Vec3) -> [f64; 3] {
    [v.x + 0.0, v.y + 0.0, v.z + 0.0]
}

impl DuctRecord {
    /// The record of `duct` generated under `spec_hash`, `seed`, `index`.
    pub fn new(duct: &Duct, spec_hash: &str, seed: u64, index: u32) -> DuctRecord {
        DuctRecord {
            crate_version: env!("CARGO_PKG_VERSION").to_string(),
            spec_hash: spec_hash.to_string(),
            seed,
            index,
            side_m: duct.side_m,
            wall_thickness_m: WALL_THICKNESS_M,
            redraws: duct.redraws,
            length_m: duct.length_m(),
            segments: duct
                .segments()
                .iter()
                .map(|s| SegmentRecord {
                    start: arr(s.start),
                    end: arr(s.end),
                    dir: arr(s.dir),
                    u: arr(s.u),
                    w: arr(s.w),
                    length_m: s.length_m,
                    turn_deg: s.turn_rad * (180.0 / core::f64::consts::PI) + 0.0,
                })
                .collect(),
            waypoints: duct.waypoints().iter().map(|&p| arr(p)).collect(),
        }
    }

    /// Pretty JSON (serde_json's shortest round-trip floats; deterministic) with a final newline.
    pub fn to_json(&self) -> String {
        let mut s = serde_json::to_string_pretty(self).expect("record serialises");
        s.push('\n');
        s
    }
}
