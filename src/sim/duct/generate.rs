//! Generation: draw a duct's segments from its seed stream and reject what the module docs
//! rule out; precompute the query data.

use super::*;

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
        let nseg = sc.segments.len();
        let half = 0.5 * side_m;
        let ext = END_EXTENSION_FACTOR * side_m;
        sc.check_separation(sep_factor * side_m)?;
        sc.fill_geom();
        self.nseg = nseg;
        self.turns.clear();
        self.turns.extend(sc.segments.iter().map(|s| s.turn_rad));
        self.side_m = side_m;
        self.half = half;
        self.ext = ext;
        self.redraws = redraws;
        sc.wall_bounds(half + WALL_THICKNESS_M)?;
        sc.check_touch(half, ext)?;
        self.fill_lanes(sc, ext);
        self.fill_rest();
        Ok(())
    }

    /// Sets every field of every query block (the old duct's blocks are overwritten) but
    /// `rest`: its geometry and the bounding sphere of its segments' slab regions, m.
    fn fill_lanes(&mut self, sc: &BuildScratch, ext: f64) {
        let (segments, geom, reach4) = (&sc.segments, &sc.geom, &sc.reach4);
        let nseg = segments.len();
        self.lanes.resize(nseg.div_ceil(LANES), GeomLanes::EMPTY);
        let axes = self.plane.is_none();
        for ((b, &rb), g) in reach4.iter().enumerate().zip(self.lanes.iter_mut()) {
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
    }

    /// Each block's `rest`: with two blocks the other's sphere; with more, one around the
    /// others' spheres (centred on the mean of their centres; the slack covers rounding).
    fn fill_rest(&mut self) {
        let blocks = &mut self.lanes;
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
    }
}

impl BuildScratch {
    /// (a) centerline separation of non-adjacent segments, at least `min_sep` m. A pair whose
    /// bounding spheres (centre at the midpoint, radius half the length) are farther apart
    /// than `min_sep` plus a margin far above the rounding error cannot be rejected: skip its
    /// exact distance (same decisions, fewer divisions).
    fn check_separation(&mut self, min_sep: f64) -> Result<(), Reject> {
        let segments = &self.segments;
        let nseg = segments.len();
        // Centre and radius of each centerline segment's bounding sphere; a pair is "far" when
        // the centres are more than `clearance` plus both radii apart (compared squared).
        // Four `j` at a time: each lane is the scalar test's operations in its order.
        let nb = nseg.div_ceil(LANES);
        sphere_blocks(&mut self.spheres, nseg, |i| {
            let s = &segments[i];
            ((s.start + s.end) * 0.5, 0.5 * s.length_m)
        });
        let spheres = &self.spheres;
        let sphere = |i: usize| {
            let (s, k) = (&spheres[i / LANES], i % LANES);
            (Vec3::new(s.0.x.0[k], s.0.y.0[k], s.0.z.0[k]), s.1 .0[k])
        };
        for i in 0..nseg {
            let si = sphere(i);
            for jb in (i + 2) / LANES..nb {
                let mut m = near(nseg, i, si, spheres, jb, F4::splat(min_sep));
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
        Ok(())
    }

    /// The segments' query geometry into `geom`. A joint's normal is computed once: the exit
    /// normal of one segment is the entry normal of the next.
    fn fill_geom(&mut self) {
        let (segments, geom) = (&self.segments, &mut self.geom);
        let nseg = segments.len();
        geom.clear();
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
    }

    /// (b) non-degenerate prisms, at the outer face of the wall solids (half-side `outer`, m;
    /// used by (b), (c) and the broad-phase bound), and an upper bound of each wall solid's
    /// distance from its centerline segment, used by (c) and the probe's block bounds: a
    /// corner at `off` (|off|² = 2·outer²) across and `t` along the axis is
    /// `√(|off|² + excess(t)²)` from the segment, excess the part of `t` outside [0, len] (the
    /// corner's mitre offset t_in or t_out; `off ⟂ dir` to rounding). The slack covers
    /// rounding (≈1e-15 m) many times over. (The exact maximum, which the exact collision
    /// test's broad phase uses, is computed with the parry3d walls.) Fills `corners`,
    /// `reach`, `hull` and their blocks.
    fn wall_bounds(&mut self, outer: f64) -> Result<(), Reject> {
        let (segments, geom) = (&self.segments, &self.geom);
        let nseg = segments.len();
        self.corners.clear();
        self.reach.clear();
        self.hull.clear();
        for (i, seg) in segments.iter().enumerate() {
            let (vin, vout, excess) = prism_lanes(geom, i, outer, 0.0);
            let gap = (vout - vin).dot(V3::splat(seg.dir));
            // `!(gap > 0)`: also rejects a NaN gap.
            if !gap.gt(F4::splat(0.0)).all() {
                return Err(Reject::Short { i });
            }
            let x = excess.0.iter().fold(0.0, |m, &e| fmax(m, e));
            let r = (2.0 * outer * outer + x * x).sqrt();
            self.reach.push(r * (1.0 + 1e-9) + 1e-9);
            self.corners.push((vin, vout));
            // The wall solid's bounding sphere: the corners' centroid and the largest distance
            // of a corner from it (the root of the largest squared one: `sqrt` is correctly
            // rounded and monotonic).
            let sum = vin + vout;
            let c = Vec3::new(hsum(sum.x), hsum(sum.y), hsum(sum.z)) * (1.0 / 8.0);
            let cc = V3::splat(c);
            let r2 = (vin - cc).norm2().fmax((vout - cc).norm2());
            self.hull
                .push((c, r2.0.iter().fold(0.0, |m, &e| fmax(m, e)).sqrt()));
        }
        let wall_reach = &self.reach;
        self.reach4.clear();
        self.reach4.extend(
            (0..nseg.div_ceil(LANES))
                .map(|b| F4::from_fn(|k| wall_reach.get(LANES * b + k).map_or(f64::NAN, |&r| r))),
        );
        let hull = &self.hull;
        sphere_blocks(&mut self.hull4, nseg, |i| hull[i]);
        Ok(())
    }

    /// (c) free space of each segment (half-side `half`, open ends extended by `ext`, m) stays
    /// off non-adjacent walls. A pair whose bounding spheres are apart skips the
    /// separating-axis test with the test's own answer (disjoint bounds are separated, by far
    /// more than rounding): the wall solids' spheres, free space i's radius grown by E at an
    /// open end (free space i lies inside wall solid i but for the extension). A polytope is
    /// built only when a pair needs it.
    fn check_touch(&mut self, half: f64, ext: f64) -> Result<(), Reject> {
        let nseg = self.segments.len();
        let nb = nseg.div_ceil(LANES);
        let geom = &self.geom;
        self.solid.clear();
        self.solid.resize_with(nseg, || None);
        let (solid, corners, hull4) = (&mut self.solid, &self.corners, &self.hull4);
        for (i, &(ci, ri)) in self.hull.iter().enumerate() {
            let end_ext = if i == 0 || i + 1 == nseg { ext } else { 0.0 };
            let mut free_i: Option<Poly> = None;
            for jb in 0..nb {
                let mut m = near(nseg, i, (ci, ri + end_ext), hull4, jb, F4::splat(0.0));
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
        Ok(())
    }
}

/// Bit k: pair (i, 4 jb + k) of `nseg` segments is not far (`!(d² > reach²)`, so NaN is not
/// far): sphere `(ci, ri)` of i against block `jb` of `blocks`, `clearance` m apart. Only
/// lanes that are segments `j` with |i − j| ≥ 2 are asked for.
#[inline]
fn near(
    nseg: usize,
    i: usize,
    (ci, ri): (Vec3, f64),
    blocks: &[(V3, F4)],
    jb: usize,
    clearance: F4,
) -> u32 {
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
