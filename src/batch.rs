//! A vectorised batch of independent envs with auto-reset (SPEC §5).
//!
//! Env `i` plays episodes `0, 1, 2, …` of slot `i`, each addressed by
//! `EpisodeKey::train(master, i, episode)`, so its ducts come from its own streams. Observations
//! live in one contiguous `[N × obs_dim]` f32 buffer. Stepping splits the envs into contiguous
//! chunks that the threads take as they come free; each env's step is independent, so 1, 2 or N threads give the same
//! bytes as stepping the envs one by one.

use crate::env::{Env, EpisodeKey, Step};
use crate::hugepages::HugeRegions;

/// Envs handed to [`Env::step_many`] at once (the duct-flight env's SIMD lanes).
const BLOCK: usize = 4;
/// How many envs ahead [`VecEnv::step`] asks for the first level of an env's data.
const PREFETCH_FAR: usize = 8;
/// How many envs ahead it asks for the second level.
const PREFETCH_NEAR: usize = 4;
/// How many envs ahead it asks for an env's state itself (which the first level reads).
const PREFETCH_STATE: usize = 16;

/// Envs per unit of work a thread takes when several step the batch (a multiple of
/// [`BLOCK`]; each unit's first envs miss their prefetch, so not much smaller).
const CHUNK_ENVS: usize = 256;

/// Batches of at least this many envs ask for huge pages ([`crate::hugepages`]); smaller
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
        let states: Vec<E::State> = (0..n)
            .map(|i| env.reset(&EpisodeKey::train(master, i as u32, 0)))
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
            huge: (0, 0),
        };
        v.use_huge_pages();
        v
    }

    /// Asks for huge pages under the batch's memory and what its states own (a hint; see
    /// [`crate::hugepages`]), for batches of [`HUGE_PAGE_MIN_ENVS`] or more.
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

    /// Steps every env with `actions` (`[N × act_dim]`), auto-resetting finished ones.
    pub fn step(&mut self, actions: &[f32]) {
        let n = self.len();
        let (od, ad) = (self.env.obs_dim(), self.env.act_dim());
        assert_eq!(actions.len(), n * ad, "actions must be [N × act_dim]");
        let chunk = n.div_ceil(self.threads);
        let env = self.env;
        let master = self.master;
        let work = |base: usize,
                    states: &mut [E::State],
                    episodes: &mut [u64],
                    obs: &mut [f32],
                    fobs: &mut [f32],
                    steps: &mut [Step]| {
            let len = states.len();
            let mut j = 0;
            while j < len {
                let b = BLOCK.min(len - j);
                // Out-of-line env data (a duct per env) is fetched ahead: the batch is
                // otherwise bound by the latency of those cache misses.
                for q in j..j + b {
                    if q + PREFETCH_STATE < len {
                        crate::duct::prefetch_span(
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
                env.step_many(
                    &mut states[j..j + b],
                    &actions[i0 * ad..(i0 + b) * ad],
                    &mut steps[j..j + b],
                );
                for q in j..j + b {
                    let st = steps[q];
                    if st.terminated || st.truncated {
                        let i = base + q;
                        env.observe(&states[q], &mut fobs[q * od..(q + 1) * od]);
                        episodes[q] += 1;
                        let key = EpisodeKey::train(master, i as u32, episodes[q]);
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
            );
            return;
        }
        // Chunks of CHUNK_ENVS envs, taken in order by whichever team thread is free (the NN
        // engine's persistent worker team: no thread spawned per step), so a thread the host
        // pauses does not hold up the batch; each chunk's slices sit behind their own lock.
        type Chunk<'c, S> = (
            usize,
            &'c mut [S],
            &'c mut [u64],
            &'c mut [f32],
            &'c mut [f32],
            &'c mut [Step],
        );
        let chunk = CHUNK_ENVS.min(chunk);
        let chunks: Vec<std::sync::Mutex<Chunk<'_, E::State>>> = self
            .states
            .chunks_mut(chunk)
            .zip(self.episodes.chunks_mut(chunk))
            .zip(self.obs.chunks_mut(chunk * od))
            .zip(self.final_obs.chunks_mut(chunk * od))
            .zip(self.steps.chunks_mut(chunk))
            .enumerate()
            .map(|(c, ((((s, e), o), f), st))| std::sync::Mutex::new((c * chunk, s, e, o, f, st)))
            .collect();
        let next = std::sync::atomic::AtomicUsize::new(0);
        crate::nn::par::team(self.threads.min(chunks.len()), |_, _| loop {
            let c = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
            let Some(m) = chunks.get(c) else { break };
            let mut guard = m.lock().expect("a chunk is taken by one thread only");
            let (base, s, e, o, f, st) = &mut *guard;
            work(*base, s, e, o, f, st);
        });
    }
}
