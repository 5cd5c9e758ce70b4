//! A vectorised batch of independent envs with auto-reset.
//!
//! Env `i` plays episodes `0, 1, 2, …` of slot `i`, each addressed by
//! `EpisodeKey::train(master, i, episode)`, so its ducts come from its own streams. Observations
//! live in one contiguous `[N × obs_dim]` f32 buffer. Stepping splits the envs into contiguous
//! chunks that the threads take as they come free; each env's step is independent, so 1, 2 or
//! N threads give the same bytes as stepping the envs one by one.
//!
//! # Why it is fast
//!
//! The batch env's speed comes from: four envs stepped at once in SIMD lanes (`base::lanes`: the
//! vehicle's two substeps of Genesis' update, the reward geometry with `libm::exp` as lane
//! operations, the finite-state check, the action clipping, and the observation, whose sixteen
//! computed columns become f32 rows by one 4 × 4 transpose per four columns; `Env::step_many`,
//! `Env::observe_many`), each lane's result written straight into its state (no intermediate
//! copies, and no load over two fresh stores, which stalled store forwarding: 14% of the step's
//! samples); the duct probe testing four segments at once from a structure-of-arrays copy of the
//! step data, skipping a block of segments whose bounding sphere is clear of the drone
//! (`Duct::probe_near`); a reset that redraws the env's old duct in place (`Duct::regenerate`,
//! `Env::reset_into`: no allocation, and the generator's scratch buffers are kept per thread); a
//! duct that stores only its probe blocks and turn angles (the segments and the per-segment structs
//! of the scalar queries are built from the blocks on first use), so a reset writes about half as
//! many cold cache lines; a duct generator that skips exact tests whose bounds already decide them
//! (the free-space check tests the wall solids' bounding spheres before it builds any polytope, so
//! a reset builds about one polytope pair instead of five polytopes), tests the far pairs four at a
//! time and builds each prism's corners four at a time; a planar duct that derives its cross-
//! section axes (`w = n`, `u = n × d`, the generator's own formulas) instead of storing them, so a
//! step reads 7 of a probe block's 11 cache lines; each probe block carrying the sphere of all the
//! other blocks, so the probe skips them from a line it reads anyway (perf had 17% of the probe's
//! samples on the other block's cold line); the batch's memory and its ducts on 2 MiB pages
//! (`base::hugepages`, `madvise(MADV_COLLAPSE)` once a batch is built, Linux ≥ 6.1; a hint that
//! changes no byte; paired runs 1.09× on 1 thread, 1.22× on 2, about what
//! `GLIBC_TUNABLES=glibc.malloc.hugetlb=1` gives; `libc`, Linux only, is the dependency for that
//! one call); each env's state prefetched 16 envs ahead and the target's block 8 ahead from an
//! address kept in the state; and, with 2 threads, the NN engine's persistent worker team instead
//! of a thread spawned per step (that alone: 0.65× the time; a job is posted without a system call
//! unless a worker sleeps), taking chunks of envs as each thread comes free (so a thread the host
//! pauses does not hold up the step), chunks that shrink from 512 to 32 envs towards the end of the
//! batch (so the thread that runs out of work first waits little for the other). Every one of these
//! gives the same bytes: lane `k` runs the scalar code's operations in the scalar code's order, a
//! skipped block provably holds neither the closest point nor the largest slab term; unit tests and
//! proptests compare each with the one-env path bit for bit (`F4::exp` with `libm::exp` on 160 k
//! values and musl's branch edges), and `generator_decisions_are_pinned` holds the generator's
//! accepted ducts, redraw counts and rejection messages (27 k ducts, 1 to 64 segments) to their
//! values before its checks were vectorised.

use crate::base::hugepages::HugeRegions;
use crate::env::{Env, EpisodeKey, Step};

/// Envs handed to [`Env::step_many`] at once (the duct-flight env's SIMD lanes).
const BLOCK: usize = 4;
/// How many envs ahead [`VecEnv::step`] asks for the first level of an env's data.
const PREFETCH_FAR: usize = 8;
/// How many envs ahead it asks for the second level.
const PREFETCH_NEAR: usize = 4;
/// How many envs ahead it asks for an env's state itself (which the first level reads).
const PREFETCH_STATE: usize = 16;

/// The largest unit of work a thread takes when several step the batch (a multiple of
/// [`BLOCK`]).
const CHUNK_MAX_ENVS: usize = 512;
/// The smallest (a multiple of [`BLOCK`]; each unit's first envs miss their prefetch, so not
/// much smaller).
const CHUNK_MIN_ENVS: usize = 32;

/// The chunk sizes for `n` envs on `threads` threads, in order: each a share of what is left
/// (`remaining / 2·threads`, "guided" scheduling) within [`CHUNK_MIN_ENVS`] (or `n / threads`
/// if less, so a small batch still splits) and [`CHUNK_MAX_ENVS`], and a multiple of
/// [`BLOCK`] but the last; they sum to `n`.
fn chunk_sizes(n: usize, threads: usize) -> Vec<usize> {
    crate::nn::par::guided_pieces(n, threads, CHUNK_MIN_ENVS, CHUNK_MAX_ENVS, BLOCK)
        .into_iter()
        .map(|(_, c)| c)
        .collect()
}

/// Batches of at least this many envs ask for huge pages ([`crate::base::hugepages`]); smaller
/// ones fit the TLB anyway.
const HUGE_PAGE_MIN_ENVS: usize = 256;

/// N envs stepped as a batch.
pub struct VecEnv<'a, E: Env> {
    env: &'a E,
    master: u64,
    states: Vec<E::State>,
    episodes: Vec<u64>,
    obs: Vec<f32>,
    steps: Vec<Step>,
    /// Observation of the state that ended an episode (before auto-reset), per env;
    /// valid where the last step's `terminated || truncated`.
    final_obs: Vec<f32>,
    threads: usize,
    /// Curriculum level of the episodes it starts ([`VecEnv::set_progress`]).
    level: u32,
    /// 2 MiB regions moved onto huge pages, of those asked for ([`VecEnv::huge_pages`]).
    huge: (usize, usize),
}

impl<'a, E: Env> VecEnv<'a, E> {
    /// `n` envs under master seed `master`, all reset to their episode 0; `threads >= 1`.
    pub fn new(env: &'a E, n: usize, master: u64, threads: usize) -> Self {
        assert!(
            n > 0 && n < (1 << 16),
            "env count {n} out of range 1..65536"
        );
        let od = env.obs_dim();
        let level = env.level_at(0);
        let states: Vec<E::State> = (0..n)
            .map(|i| env.reset(&EpisodeKey::train(master, i as u32, 0).at_level(level)))
            .collect();
        let mut obs = vec![0.0; n * od];
        for (s, o) in states.iter().zip(obs.chunks_exact_mut(od)) {
            env.observe(s, o);
        }
        let mut v = VecEnv {
            env,
            master,
            states,
            episodes: vec![0; n],
            obs,
            steps: vec![Step::default(); n],
            final_obs: vec![0.0; n * od],
            threads: threads.max(1),
            level,
            huge: (0, 0),
        };
        v.use_huge_pages();
        v
    }

    /// Asks for huge pages under the batch's memory and what its states own (a hint; see
    /// [`crate::base::hugepages`]), for batches of [`HUGE_PAGE_MIN_ENVS`] or more.
    fn use_huge_pages(&mut self) {
        if self.len() < HUGE_PAGE_MIN_ENVS {
            self.huge = (0, 0);
            return;
        }
        let mut r = HugeRegions::default();
        r.add_slice(&self.states);
        r.add_slice(&self.episodes);
        r.add_slice(&self.obs);
        r.add_slice(&self.steps);
        r.add_slice(&self.final_obs);
        for s in &self.states {
            self.env.state_memory(s, &mut |p, n| r.add(p, n));
        }
        self.huge = r.collapse();
    }

    /// How many 2 MiB regions under the batch's memory the kernel put on huge pages at the
    /// last build or [`restore`](Self::restore), of how many were asked for: `(0, 0)` below
    /// 256 envs (not asked) and on systems other than Linux. A hint's outcome: no result
    /// depends on it, only speed.
    pub fn huge_pages(&self) -> (usize, usize) {
        self.huge
    }

    /// Number of envs.
    pub fn len(&self) -> usize {
        self.states.len()
    }
    /// Always false (a batch has at least one env).
    pub fn is_empty(&self) -> bool {
        false
    }
    /// The current observations, `[N × obs_dim]`.
    pub fn obs(&self) -> &[f32] {
        &self.obs
    }
    /// The last step's results, one per env.
    pub fn steps(&self) -> &[Step] {
        &self.steps
    }
    /// The observations at episode end (before reset), `[N × obs_dim]`; see the field docs.
    pub fn final_obs(&self) -> &[f32] {
        &self.final_obs
    }
    /// The current states.
    pub fn states(&self) -> &[E::State] {
        &self.states
    }
    /// The episode counter of each env.
    pub fn episodes(&self) -> &[u64] {
        &self.episodes
    }
    /// The wrapped env.
    pub fn env(&self) -> &E {
        self.env
    }
    /// Sets the thread count (results do not depend on it).
    pub fn set_threads(&mut self, threads: usize) {
        self.threads = threads.max(1);
    }

    /// Sets the training progress (PPO update or SAC timestep): episodes started from now on
    /// get the env's curriculum level at `progress` ([`Env::level_at`]). A batch starts at
    /// progress 0.
    pub fn set_progress(&mut self, progress: u64) {
        self.level = self.env.level_at(progress);
    }

    /// Restores the batch from saved states and episode counters (checkpoint resume).
    pub fn restore(&mut self, states: Vec<E::State>, episodes: Vec<u64>) {
        assert_eq!(states.len(), self.len());
        assert_eq!(episodes.len(), self.len());
        let od = self.env.obs_dim();
        for (s, o) in states.iter().zip(self.obs.chunks_exact_mut(od)) {
            self.env.observe(s, o);
        }
        self.states = states;
        self.episodes = episodes;
        self.use_huge_pages();
    }

    /// Restarts every env: env `i` on its episode `episodes[i]` of master seed `master`
    /// (`EpisodeKey::train(master, i, episodes[i])`), and later auto-resets go on from there
    /// under `master`. The batch's buffers are reused (their addresses do not change); the
    /// last step's results are cleared. `VecEnv::new(env, n, master, t)` is this with all
    /// episodes 0: the same states and observations.
    ///
    /// # Panics
    /// If `episodes.len()` is not the batch's length.
    pub fn reset_all(&mut self, master: u64, episodes: &[u64]) {
        assert_eq!(episodes.len(), self.len(), "one episode index per env");
        let od = self.env.obs_dim();
        self.master = master;
        for (i, (s, &e)) in self.states.iter_mut().zip(episodes).enumerate() {
            self.env.reset_into(
                &EpisodeKey::train(master, i as u32, e).at_level(self.level),
                s,
            );
        }
        self.episodes.copy_from_slice(episodes);
        for (s, o) in self.states.iter().zip(self.obs.chunks_exact_mut(od)) {
            self.env.observe(s, o);
        }
        self.steps.fill(Step::default());
    }

    /// The master seed the batch's episodes are drawn under.
    pub fn master(&self) -> u64 {
        self.master
    }

    /// Steps every env with `actions` (`[N × act_dim]`), auto-resetting finished ones.
    pub fn step(&mut self, actions: &[f32]) {
        let env = self.env;
        let mut none = vec![(); self.len()];
        self.step_with(actions, &mut none, &|s, a, o, _| env.step_many(s, a, o));
    }

    /// [`step`](Self::step) with the stepping of each block of envs done by `f(states,
    /// actions, out, extra)` instead of [`Env::step_many`]: `f` must leave the states and
    /// `out` as `step_many` would (then the batch's results are `step`'s, bit for bit); it may
    /// also write a per-env record into `extra` (`extra` is split with the states: entry `i`
    /// belongs to env `i`). It sees the states after the step and before any auto-reset, so
    /// it can read how an episode ended. Called from the batch's threads, each block once.
    ///
    /// # Panics
    /// If `actions` is not `[N × act_dim]` or `extra` not `N` long.
    pub fn step_with<I, F>(&mut self, actions: &[f32], extra: &mut [I], f: &F)
    where
        I: Send,
        F: Fn(&mut [E::State], &[f32], &mut [Step], &mut [I]) + Sync,
    {
        let n = self.len();
        let (od, ad) = (self.env.obs_dim(), self.env.act_dim());
        assert_eq!(actions.len(), n * ad, "actions must be [N × act_dim]");
        assert_eq!(extra.len(), n, "one record per env");
        let env = self.env;
        let master = self.master;
        let level = self.level;
        let work = |base: usize,
                    states: &mut [E::State],
                    episodes: &mut [u64],
                    obs: &mut [f32],
                    fobs: &mut [f32],
                    steps: &mut [Step],
                    extra: &mut [I]| {
            let len = states.len();
            let mut j = 0;
            while j < len {
                let b = BLOCK.min(len - j);
                // Out-of-line env data (a duct per env) is fetched ahead: the batch is
                // otherwise bound by the latency of those cache misses.
                for q in j..j + b {
                    if q + PREFETCH_STATE < len {
                        crate::sim::duct::prefetch_span(
                            &states[q + PREFETCH_STATE] as *const E::State as *const u8,
                            std::mem::size_of::<E::State>(),
                        );
                    }
                    if q + PREFETCH_FAR < len {
                        env.prefetch(&states[q + PREFETCH_FAR], false);
                    }
                    if q + PREFETCH_NEAR < len {
                        env.prefetch(&states[q + PREFETCH_NEAR], true);
                    }
                }
                let i0 = base + j;
                f(
                    &mut states[j..j + b],
                    &actions[i0 * ad..(i0 + b) * ad],
                    &mut steps[j..j + b],
                    &mut extra[j..j + b],
                );
                for q in j..j + b {
                    let st = steps[q];
                    if st.terminated || st.truncated {
                        let i = base + q;
                        env.observe(&states[q], &mut fobs[q * od..(q + 1) * od]);
                        episodes[q] += 1;
                        let key = EpisodeKey::train(master, i as u32, episodes[q]).at_level(level);
                        env.reset_into(&key, &mut states[q]);
                    }
                }
                env.observe_many(&states[j..j + b], &mut obs[j * od..(j + b) * od]);
                j += b;
            }
        };
        if self.threads == 1 || n < 2 {
            work(
                0,
                &mut self.states,
                &mut self.episodes,
                &mut self.obs,
                &mut self.final_obs,
                &mut self.steps,
                extra,
            );
            return;
        }
        // Chunks taken in order by whichever team thread is free (the NN engine's persistent
        // worker team: no thread spawned per step), so a thread the host pauses does not hold
        // up the batch; shrinking towards the end (`chunk_sizes`), so the thread that runs out
        // of work first waits little for the other's last chunk. Each chunk's slices sit
        // behind their own lock.
        type Chunk<'c, S, I> = (
            usize,
            &'c mut [S],
            &'c mut [u64],
            &'c mut [f32],
            &'c mut [f32],
            &'c mut [Step],
            &'c mut [I],
        );
        let mut chunks: Vec<std::sync::Mutex<Chunk<'_, E::State, I>>> = Vec::new();
        let (mut s, mut e, mut o, mut f, mut st, mut x) = (
            &mut self.states[..],
            &mut self.episodes[..],
            &mut self.obs[..],
            &mut self.final_obs[..],
            &mut self.steps[..],
            extra,
        );
        let (mut base, mut spans) = (0, Vec::new());
        for c in chunk_sizes(n, self.threads) {
            let (s0, s1) = s.split_at_mut(c);
            let (e0, e1) = e.split_at_mut(c);
            let (o0, o1) = o.split_at_mut(c * od);
            let (f0, f1) = f.split_at_mut(c * od);
            let (t0, t1) = st.split_at_mut(c);
            let (x0, x1) = x.split_at_mut(c);
            chunks.push(std::sync::Mutex::new((base, s0, e0, o0, f0, t0, x0)));
            (s, e, o, f, st, x) = (s1, e1, o1, f1, t1, x1);
            spans.push((base, c));
            base += c;
        }
        let pieces = crate::nn::par::Pieces::new(spans);
        let threads = crate::nn::par::governor::effective(self.threads.min(chunks.len()));
        crate::nn::par::team(threads, |tid, _| {
            pieces.take_indexed(tid, |next| {
                while let Some(c) = next() {
                    let mut guard = chunks[c]
                        .lock()
                        .expect("a chunk is taken by one thread only");
                    let (base, s, e, o, f, st, x) = &mut *guard;
                    work(*base, s, e, o, f, st, x);
                }
            });
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The batch's observations, rewards, flags, episode counters and final observations as
    /// bits.

    #[test]
    fn chunks_cover_the_batch_shrink_and_split_small_batches() {
        for (n, t) in [
            (4096, 2),
            (4096, 3),
            (1000, 2),
            (16, 2),
            (9, 2),
            (5, 3),
            (1, 2),
        ] {
            let c = chunk_sizes(n, t);
            assert_eq!(c.iter().sum::<usize>(), n, "{n} {t}: {c:?}");
            assert!(c.iter().all(|&x| x > 0), "{n} {t}: {c:?}");
            // Multiples of BLOCK but the last; never growing.
            assert!(
                c[..c.len() - 1].iter().all(|&x| x % BLOCK == 0),
                "{n} {t}: {c:?}"
            );
            assert!(c.windows(2).all(|w| w[1] <= w[0]), "{n} {t}: {c:?}");
            if n >= 2 * BLOCK {
                assert!(c.len() >= 2, "{n} {t}: {c:?}");
            }
        }
        let c = chunk_sizes(4096, 2);
        assert_eq!(c[0], 512, "{c:?}");
        assert!(*c.last().unwrap() <= 32 && c.len() < 24, "{c:?}");
    }
}
