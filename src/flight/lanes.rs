//! The four-lane step: one env step for four flights at once in f64 lanes, bit for bit the
//! scalar step (`advance`), with its observation and the per-env reward breakdown.

use super::*;

impl DuctFlight {
    /// [`advance`](Self::advance) of four states at once, in place (`actions` is
    /// `[4 × ACT_DIM]`): the vehicle, the geometry of the reward and the terms in SIMD lanes;
    /// each state's update, its `out` entry and the breakdown passed to `info(k, ..)` equal
    /// `advance` of that state bit for bit. Only where `model.lanes_apply()`.
    #[inline(always)]
    pub(super) fn advance4(
        &self,
        st: &mut [FlightState],
        actions: &[f32],
        out: &mut [Step],
        mut info: impl FnMut(usize, &StepInfo),
    ) {
        let a = clip_actions4(actions);
        // Per lane: its episode's draw (one lookup per step), its model's lane values (a
        // randomised draw's, else the spec's), the action the rotors run (the previous one
        // under latency), and the rotor speeds after the lag.
        let draws: [Option<&EpisodeDraw>; LANES] = std::array::from_fn(|k| self.draw(&st[k]));
        let lm: [&LaneModel; LANES] =
            std::array::from_fn(|k| draws[k].map_or(&self.lane_model, |d| &d.lane));
        let drawn;
        let params = if self.randomize.is_some() {
            drawn = Params4::gather(lm, &self.model);
            &drawn
        } else {
            &self.params4
        };
        let cmd: [[f64; ACT_DIM]; LANES] = std::array::from_fn(|k| {
            let m = lm[k];
            let late = draws[k].map_or(self.latency, |d| d.latency);
            let run = if late { st[k].prev_action } else { a[k] };
            m.rotor_speeds(
                &st[k].dynamics.rpm,
                &run.map(|x| self.model.rpm_of_clipped(x)),
            )
        });
        let (seg_i, seg_dir, wp) = {
            let ducts: [&Arc<Duct>; LANES] = std::array::from_fn(|k| self.duct(&st[k]));
            let seg_i: [usize; LANES] =
                std::array::from_fn(|k| (st[k].target as usize).min(ducts[k].num_segments() - 1));
            let seg_dir = V3::gather(std::array::from_fn(|k| ducts[k].direction(seg_i[k])));
            let wp = V3::gather(std::array::from_fn(|k| ducts[k].waypoint(seg_i[k])));
            (seg_i, seg_dir, wp)
        };
        let d0 = State4::gather(std::array::from_fn(|k| &st[k].dynamics));
        let mut d1 = d0;
        self.model.step4(params, &mut d1, &cmd);
        let env = &self.spec.env;
        let w = &self.weights;
        let sp = F4::splat;
        let zero = sp(0.0);

        let to_wp0 = wp - d0.p;
        let dist0 = to_wp0.norm();
        let dir0 = V3::select(dist0.gt(zero), to_wp0.scale(sp(1.0) / dist0), V3::default());
        let to_wp = wp - d1.p;
        let up = d1.q.body_z();
        let fwd = d1.q.body_x();
        let (horiz, h_min) = if self.heading_velocity {
            let h = V3 {
                x: d1.v.x,
                y: d1.v.y,
                z: zero,
            };
            (h, sp(HEADING_MIN_SPEED_M_S))
        } else {
            let h = V3 {
                x: to_wp.x,
                y: to_wp.y,
                z: zero,
            };
            (h, zero)
        };
        let hn = horiz.norm();
        let d_h = V3::select(hn.gt(h_min), horiz.scale(sp(1.0) / hn), V3::default());
        let v_err = d1.v - seg_dir * env.target_speed_m_s;
        let v_exp = (sp(-env.beta_v) * v_err.norm()).exp();
        let r0 = sp(w[0]) * (d1.p - d0.p).dot(dir0);
        let r3 = sp(w[3]) * (sp(env.alpha_yaw) * fwd.dot(d_h) + sp(env.alpha_level) * up.z)
            / sp(env.alpha_yaw + env.alpha_level);
        let r4 = sp(-w[4]) * d1.w.norm2();
        let wp2 = to_wp.norm2();
        // `DynState::is_finite` per lane: the rotor speeds (the commands) and the rest.
        let inf = sp(f64::INFINITY);
        let fin = (0..ACT_DIM).fold(d1.finite(), |m, i| {
            m.and(F4::from_fn(|k| cmd[k][i]).abs().lt(inf))
        });
        for (k, (s, o)) in st.iter_mut().zip(out.iter_mut()).enumerate().take(LANES) {
            let before = s.before();
            // The duct through its own field, so the state's other fields can be written.
            let duct: &Duct = s.duct.duct.get_or_init(|| Arc::new(self.duct_for(&s.key)));
            // The position from the lanes, not read back from the state just written (a
            // load spanning two fresh stores stalls).
            let probe = duct.probe_near(d1.p.lane(k), seg_i[k]);
            s.dynamics = d1.lane(k, cmd[k]);
            let dk = &s.dynamics;
            let mut r = [0.0; NUM_TERMS];
            r[0] = r0.0[k];
            r[2] = w[2] * v_exp.0[k];
            r[3] = r3.0[k];
            r[4] = r4.0[k];
            let (target, inf) = self.conclude(
                before,
                duct,
                &a[k],
                dk,
                fin.get(k),
                &probe,
                r,
                wp2.0[k],
                up.z.0[k],
            );
            s.target = target;
            s.steps += 1;
            s.prev_action = a[k];
            s.record_arc(probe.closest.arc_m);
            *o = inf.step;
            info(k, &inf);
        }
    }

    /// [`Env::observe`] of four states into `obs` (`[4 × OBS_DIM]`), the geometry in SIMD
    /// lanes; each row equals `observe` of its state bit for bit.
    pub(super) fn observe4(&self, st: &[FlightState], obs: &mut [f32]) {
        let env = &self.spec.env;
        let tp = V3::gather(std::array::from_fn(|k| self.target_point(&st[k])));
        let d = State4::gather(std::array::from_fn(|k| &st[k].dynamics));
        let rel = tp - d.p;
        let n = rel.norm();
        let zero = F4::splat(0.0);
        let unit = V3::select(n.gt(zero), rel.scale(F4::splat(1.0) / n), V3::default());
        let rel_b = d.q.inverse_rotate(unit);
        let v_b = d.q.inverse_rotate(d.v);
        let (ps, vs, ws) = (env.pos_obs_scale, env.vel_obs_scale, env.ang_obs_scale);
        let (rel, v_b, w) = (rel * ps, v_b * vs, d.w * ws);
        // `obs_row`'s values as columns: `clip1` is `clamp` (−1 > x ? −1 : x, then
        // 1 < x ? 1 : x; NaN stays NaN), then `as f32` in `rows16`.
        let (lo, hi) = (F4::splat(-1.0), F4::splat(1.0));
        let c = |x: F4| hi.fmin(lo.fmax(x));
        let cols = [
            c(rel.x),
            c(rel.y),
            c(rel.z),
            rel_b.x,
            rel_b.y,
            rel_b.z,
            d.q.w,
            d.q.x,
            d.q.y,
            d.q.z,
            c(v_b.x),
            c(v_b.y),
            c(v_b.z),
            c(w.x),
            c(w.y),
            c(w.z),
        ];
        let fin = crate::base::lanes::rows16(&cols, obs, OBS_DIM);
        for (k, s) in st.iter().enumerate() {
            let row = &mut obs[k * OBS_DIM..(k + 1) * OBS_DIM];
            row[16..].copy_from_slice(&s.prev_action);
            if fin & (1 << k) == 0 || !s.prev_action.iter().all(|x| x.is_finite()) {
                // `write_obs`: non-finite values as 0.
                row.iter_mut()
                    .for_each(|x| *x = if x.is_finite() { *x } else { 0.0 });
            }
        }
    }

    /// [`Env::step_many`] that also reports each state's breakdown into `info` (same length
    /// as `states`): the same states and `out` as `step_many` (the SIMD lanes for a block of
    /// four where the dynamics allow), and `info[k]` equal to what
    /// [`step_info_mut`](Self::step_info_mut) returns for state `k`, bit for bit.
    pub fn step_many_info(
        &self,
        states: &mut [FlightState],
        actions: &[f32],
        out: &mut [Step],
        info: &mut [StepInfo],
    ) {
        if states.len() == LANES && self.lanes_step() {
            self.advance4(states, actions, out, |k, i| info[k] = *i);
            return;
        }
        for (k, ((s, o), inf)) in states
            .iter_mut()
            .zip(out.iter_mut())
            .zip(info.iter_mut())
            .enumerate()
        {
            *inf = self.step_info_mut(s, &actions[k * ACT_DIM..(k + 1) * ACT_DIM]);
            *o = inf.step;
        }
    }
}

/// [`clip_action`] of four actions (`actions` is `[4 × ACT_DIM]`), all sixteen values at once.
#[inline(always)]
pub(super) fn clip_actions4(actions: &[f32]) -> [[f32; ACT_DIM]; LANES] {
    let x: &[f32; LANES * ACT_DIM] = actions[..LANES * ACT_DIM].try_into().expect("four actions");
    let c = x.map(clip_value);
    std::array::from_fn(|k| std::array::from_fn(|i| c[k * ACT_DIM + i]))
}
