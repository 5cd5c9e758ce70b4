//! Queries: the centerline, waypoints, frames and the signed distance, scalar and in four-lane
//! blocks (one pass over the segments per env step).

use super::*;

impl Duct {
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
}
