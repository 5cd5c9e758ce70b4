//! The duct: a procedurally generated square tube (paper §III-B). Pure geometry.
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
use crate::base::validate::Section;
use serde::{Deserialize, Serialize};
use std::sync::OnceLock;

mod export;
mod generate;
mod query;
pub(crate) mod walls;

pub use export::{DuctRecord, SegmentRecord};
pub use walls::Walls;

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
    pub fn validate(&self, v: &mut Section) {
        v.range_open_lo("side_m", self.side_m, 0.0, 10.0, "m");
        v.int_range("segments", self.segments as u64, 1, 64);
        let [lo, hi] = self.segment_length_m;
        v.check(
            "segment_length_m",
            lo.is_finite() && hi.is_finite() && lo > 0.0 && lo <= hi && hi <= 100.0,
            format!("[{lo}, {hi}]"),
            "allowed [min, max] with 0 < min <= max <= 100 m",
        );
        v.range_open_lo("max_turn_deg", self.max_turn_deg, 0.0, 90.0, "degrees");
        v.range(
            "separation_factor",
            self.separation_factor,
            0.0,
            10.0,
            "× side_m",
        );
        v.int_range("max_redraws", self.max_redraws as u64, 1, 1_000_000);
        // The generator's frame (it refuses these too, but a run must not get that far).
        let n = Vec3::from_array(self.plane_normal);
        let usable = n.is_finite() && n.norm2() > 1e-18;
        v.check(
            "plane_normal",
            usable,
            format!("{:?}", self.plane_normal),
            "allowed a finite, non-zero direction",
        );
        if usable {
            let n = n.normalize();
            let d0 = Vec3::from_array(self.initial_direction);
            let d0 = d0 - n * d0.dot(n);
            v.check(
                "initial_direction",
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
    pub(crate) walls: OnceLock<Walls>,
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
