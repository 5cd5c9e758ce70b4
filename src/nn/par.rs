//! A tiny fork-join team (a persistent worker pool, scoped threads as the fallback) with a
//! spinning barrier, and the [`governor`] that shrinks teams to one thread while they lose
//! time on a busy machine.
//!
//! Threads only ever split *independent* outputs (rows of a product, output features of a
//! weight gradient), or whole fixed blocks of a reduction whose block sums are then added in
//! block order, so the team size never changes a number. Where the pieces are many (a forward
//! pass's rows, the backward's blocks, the env's chunks) each thread takes the next one as it
//! becomes free ([`guided_pieces`]), so a thread that another process slows holds the others
//! up only for the piece it is on, not for a fixed share of the pass.

use std::cell::Cell;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::time::Instant;

thread_local! {
    /// Nanoseconds this thread has waited at team barriers (read by [`team`] for its caller).
    static BARRIER_WAIT_NS: Cell<u64> = const { Cell::new(0) };
    /// The caller's share of the current pass's work, where the pass hands out pieces
    /// ([`note_caller_share`]); `None`: an even split.
    static CALLER_SHARE: Cell<Option<f64>> = const { Cell::new(None) };
}

/// Called by thread 0 of a team, inside the pass, when the threads took pieces as they became
/// free: it did `done` of the pass's `total` units of work. The [`governor`] then judges the
/// team by that share instead of an even split.
pub(crate) fn note_caller_share(done: usize, total: usize) {
    if total > 0 {
        CALLER_SHARE.with(|s| s.set(Some(done as f64 / total as f64)));
    }
}

/// A reusable barrier for a fixed number of threads: spins briefly, then yields. Poisoned when
/// a team thread panics, so the others panic out of `wait` instead of waiting forever.
pub(crate) struct SpinBarrier {
    n: usize,
    count: AtomicUsize,
    generation: AtomicUsize,
    poisoned: AtomicBool,
}

impl SpinBarrier {
    pub(crate) fn new(n: usize) -> Self {
        SpinBarrier {
            n,
            count: AtomicUsize::new(0),
            generation: AtomicUsize::new(0),
            poisoned: AtomicBool::new(false),
        }
    }

    /// Blocks until all `n` threads have called `wait` (for this generation).
    ///
    /// # Panics
    /// If another thread of the team panicked (it will never arrive).
    pub(crate) fn wait(&self) {
        if self.n <= 1 {
            return;
        }
        let gen = self.generation.load(Ordering::Acquire);
        if self.count.fetch_add(1, Ordering::AcqRel) + 1 == self.n {
            self.count.store(0, Ordering::Relaxed);
            self.generation.fetch_add(1, Ordering::Release);
        } else {
            self.wait_until(|| self.generation.load(Ordering::Acquire) != gen);
        }
    }

    /// Blocks until `ready()` holds (another thread of the team makes it so): spins briefly,
    /// then yields; the time counts as barrier wait.
    ///
    /// # Panics
    /// If another thread of the team panicked (it may never make `ready` hold).
    pub(crate) fn wait_until(&self, ready: impl Fn() -> bool) {
        if ready() {
            return;
        }
        let t0 = Instant::now();
        let mut spins = 0u32;
        while !ready() {
            if self.poisoned.load(Ordering::Acquire) {
                panic!("another thread of this NN team panicked");
            }
            if spins < 2000 {
                std::hint::spin_loop();
                spins += 1;
            } else {
                std::thread::yield_now();
            }
        }
        let waited = t0.elapsed().as_nanos() as u64;
        BARRIER_WAIT_NS.with(|w| w.set(w.get().wrapping_add(waited)));
    }
}

/// Runs `f(tid, barrier)` on `threads` threads (the caller is thread 0) and waits for all.
///
/// The other threads come from a persistent pool (spawning threads per call cost more than a
/// small pass); if the pool is busy (a concurrent team from another thread) they are scoped
/// threads spawned for this call. Either way each `tid` runs once, so results are the same.
pub(crate) fn team<F>(threads: usize, f: F)
where
    F: Fn(usize, &SpinBarrier) + Sync,
{
    let threads = threads.max(1);
    let barrier = SpinBarrier::new(threads);
    if threads == 1 {
        f(0, &barrier);
        return;
    }
    /// Poisons the barrier when its thread unwinds.
    struct PoisonOnPanic<'b>(&'b SpinBarrier);
    impl Drop for PoisonOnPanic<'_> {
        fn drop(&mut self) {
            if std::thread::panicking() {
                self.0.poisoned.store(true, Ordering::Release);
            }
        }
    }
    let job = |tid: usize| {
        let _guard = PoisonOnPanic(&barrier);
        f(tid, &barrier)
    };
    let start = Instant::now();
    let waited0 = BARRIER_WAIT_NS.with(Cell::get);
    CALLER_SHARE.with(|s| s.set(None));
    let mut own_ns = 0u64;
    if pool::run(threads, &job, &mut own_ns) {
        let pass_ns = start.elapsed().as_nanos() as u64;
        let waited = BARRIER_WAIT_NS.with(Cell::get).wrapping_sub(waited0);
        let share = CALLER_SHARE
            .with(Cell::take)
            .unwrap_or(1.0 / threads as f64);
        governor::record(threads, pass_ns, own_ns.saturating_sub(waited), share);
        return;
    }
    // Every thread is joined here, so the first panic's own payload (not scope's generic one)
    // reaches the caller.
    std::thread::scope(|s| {
        let others: Vec<_> = (1..threads)
            .map(|tid| {
                let job = &job;
                s.spawn(move || job(tid))
            })
            .collect();
        let mut first = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| job(0))).err();
        for h in others {
            if let Err(p) = h.join() {
                first.get_or_insert(p);
            }
        }
        if let Some(p) = first {
            std::panic::resume_unwind(p);
        }
    });
}

/// The persistent worker pool behind [`team`].
mod pool {
    use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
    use std::sync::{Condvar, Mutex, OnceLock};
    use std::time::{Duration, Instant};

    /// How long an idle worker spins for the next job before it sleeps (back-to-back passes
    /// then start without a wake-up).
    const SPIN: Duration = Duration::from_micros(200);

    type Job = dyn Fn(usize) + Sync;

    struct Shared {
        /// Serialises teams: one job at a time.
        busy: Mutex<()>,
        /// The job (a lifetime-erased pointer, valid while `remaining > 0`) and its size.
        slot: Mutex<(Option<*const Job>, usize)>,
        wake: Condvar,
        /// Bumped per job; workers watch it.
        generation: AtomicU64,
        /// Workers still running the current job.
        remaining: AtomicUsize,
        /// Workers that hold or wait for `slot` to sleep on `wake` (counted under `slot`).
        sleepers: AtomicUsize,
        /// A worker's job panicked.
        panicked: AtomicUsize,
        /// The first panicking worker's payload, re-raised in the caller.
        payload: Mutex<Option<Box<dyn std::any::Any + Send>>>,
        workers: Mutex<usize>,
    }

    // SAFETY: the raw job pointer is only dereferenced while the submitting `run` call waits
    // for `remaining` to reach 0, i.e. while the pointee is alive; `Job` is `Sync`.
    unsafe impl Send for Shared {}
    unsafe impl Sync for Shared {}

    fn shared() -> &'static Shared {
        static S: OnceLock<Shared> = OnceLock::new();
        S.get_or_init(|| Shared {
            busy: Mutex::new(()),
            slot: Mutex::new((None, 0)),
            wake: Condvar::new(),
            generation: AtomicU64::new(0),
            remaining: AtomicUsize::new(0),
            sleepers: AtomicUsize::new(0),
            panicked: AtomicUsize::new(0),
            payload: Mutex::new(None),
            workers: Mutex::new(0),
        })
    }

    /// Runs `job(1..threads)` on pool workers and `job(0)` here; false (nothing run) if the
    /// pool is in use by another thread.
    pub(super) fn run<'a>(
        threads: usize,
        job: &'a (dyn Fn(usize) + Sync + 'a),
        own_ns: &mut u64,
    ) -> bool {
        let sh = shared();
        let Ok(_guard) = sh.busy.try_lock() else {
            return false;
        };
        {
            let mut w = sh.workers.lock().unwrap();
            // A new worker starts from the current generation, so it takes the job posted
            // below even if it first runs after the post.
            let gen = sh.generation.load(Ordering::SeqCst);
            while *w < threads - 1 {
                let index = *w + 1;
                std::thread::Builder::new()
                    .name(format!("ductbench-nn-{index}"))
                    .spawn(move || worker(index, gen))
                    .expect("spawn an NN worker thread");
                *w += 1;
            }
        }
        // SAFETY (lifetime erasure): `job` outlives this call, and the call returns only after
        // every worker has finished with it (`remaining == 0`).
        let ptr: *const Job =
            unsafe { std::mem::transmute::<&'a (dyn Fn(usize) + Sync + 'a), &'static Job>(job) };
        sh.remaining.store(threads - 1, Ordering::SeqCst);
        {
            let mut slot = sh.slot.lock().unwrap();
            *slot = (Some(ptr), threads);
            sh.generation.fetch_add(1, Ordering::SeqCst);
        }
        // Outside the lock (a spinning worker that saw the new generation takes the lock at
        // once), and only for sleeping workers: a wake-up is a system call. A worker counts
        // itself in `sleepers` under the lock before it checks the generation, so one that
        // is asleep, or about to sleep on the old generation, is counted here.
        if sh.sleepers.load(Ordering::SeqCst) > 0 {
            sh.wake.notify_all();
        }
        // The workers use `job` until `remaining` is 0: wait for that even if ours panics.
        let t0 = Instant::now();
        let mine = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| job(0)));
        *own_ns = t0.elapsed().as_nanos() as u64;
        let mut spins = 0u32;
        while sh.remaining.load(Ordering::Acquire) > 0 {
            if spins < 2000 {
                std::hint::spin_loop();
                spins += 1;
            } else {
                std::thread::yield_now();
            }
        }
        *sh.slot.lock().unwrap() = (None, 0);
        // Taken before any re-raise, so no count or payload is left for the next team.
        let theirs =
            (sh.panicked.swap(0, Ordering::SeqCst) > 0).then(|| sh.payload.lock().unwrap().take());
        if let Err(p) = mine {
            std::panic::resume_unwind(p);
        }
        match theirs {
            Some(Some(p)) => std::panic::resume_unwind(p),
            Some(None) => panic!("an NN worker thread panicked"),
            None => {}
        }
        true
    }

    fn worker(index: usize, mut seen: u64) {
        let sh = shared();
        loop {
            // Spin briefly for the next job, then sleep until one is posted.
            let t0 = Instant::now();
            while sh.generation.load(Ordering::Acquire) == seen && t0.elapsed() < SPIN {
                std::hint::spin_loop();
            }
            let (job, threads) = {
                let mut slot = sh.slot.lock().unwrap();
                sh.sleepers.fetch_add(1, Ordering::SeqCst);
                while sh.generation.load(Ordering::Acquire) == seen {
                    slot = sh.wake.wait(slot).unwrap();
                }
                sh.sleepers.fetch_sub(1, Ordering::SeqCst);
                seen = sh.generation.load(Ordering::Acquire);
                *slot
            };
            if let (Some(job), true) = (job, index < threads) {
                // SAFETY: see `run`: the job is alive until `remaining` reaches 0.
                let job: &Job = unsafe { &*job };
                let ok = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| job(index)));
                if let Err(p) = ok {
                    sh.payload.lock().unwrap().get_or_insert(p);
                    sh.panicked.fetch_add(1, Ordering::SeqCst);
                }
                sh.remaining.fetch_sub(1, Ordering::AcqRel);
            }
        }
    }
}

/// Shrinks teams to one thread while they lose time, and tries them again later.
///
/// After every pooled pass [`team`] reports the pass's wall-clock time, the time its caller
/// (thread 0) spent computing, barrier waits excluded, and the caller's share of the work:
/// `1 / t` for an even split of `t` threads, or what it took where the threads take pieces as
/// they become free ([`note_caller_share`]). One thread alone would take the caller's time over
/// its share, less where the threads slow each other (shared caches and memory: on this
/// project's 2-core machine two threads run a PPO update 1.46× as fast as one, not 2×); the
/// team is judged against `(t + 1) / 2t` of that (for an even split of two threads, 1.5× the
/// caller's time) plus [`SLACK_NS`] per pass, so the fixed costs of SAC's many small passes
/// never count as a lost core (without the slack, SAC's 2-thread gradient steps ran at the
/// 1-thread rate). When, over a window of passes, the team took longer, a thread of it has
/// been kept off its core (another process took it) and the others wait for its piece. Then
/// [`effective`] answers 1 for a while, so passes run on the caller alone, at the speed of one
/// core; the next window probes the team again. Each failed probe doubles the solo period
/// (from [`SOLO_MIN_MS`] to [`SOLO_MAX_MS`]), so probing costs a few percent at most; one
/// good window resets it. On an idle machine the team is never slower than its estimate and
/// nothing changes. The team size never changes a number, so neither does this.
pub mod governor {
    use std::sync::atomic::{AtomicU64, Ordering};
    use std::sync::OnceLock;
    use std::time::Instant;

    /// A window closes after this many passes and [`WINDOW_NS`] of pass time, so microsecond
    /// passes are judged together ...
    const WINDOW_PASSES: u64 = 8;
    /// ... (ns) ...
    const WINDOW_NS: u64 = 2_000_000;
    /// ... or at once after this much pass time (ns): a probe of a slow team costs one long
    /// pass, not eight.
    const WINDOW_LONG_NS: u64 = 20_000_000;
    /// Allowed per pass beyond the estimate (ns): a team's fixed costs (waking a worker,
    /// the barriers of a small or unevenly split pass) are tens of microseconds on an idle
    /// machine, while a thread kept off its core costs the scheduler's time slices
    /// (milliseconds), so short passes never look slow for their overheads.
    pub const SLACK_NS: u64 = 250_000;
    /// The first solo period (ms).
    pub const SOLO_MIN_MS: u64 = 100;
    /// The longest solo period (ms).
    pub const SOLO_MAX_MS: u64 = 3200;

    static PASSES: AtomicU64 = AtomicU64::new(0);
    static PASS_NS: AtomicU64 = AtomicU64::new(0);
    static SOLO_EST_NS: AtomicU64 = AtomicU64::new(0);
    /// Solo until this time (ns since [`epoch`]); 0 = never was.
    static SOLO_UNTIL: AtomicU64 = AtomicU64::new(0);
    static SOLO_MS: AtomicU64 = AtomicU64::new(SOLO_MIN_MS);
    /// Solo periods entered (for tests and benchmarks).
    static SOLO_PERIODS: AtomicU64 = AtomicU64::new(0);
    /// Off (always the requested size) when `DUCTBENCH_TEAM_GOVERNOR=off`.
    static OFF: OnceLock<bool> = OnceLock::new();

    fn now_ns() -> u64 {
        static EPOCH: OnceLock<Instant> = OnceLock::new();
        EPOCH.get_or_init(Instant::now).elapsed().as_nanos() as u64 + 1
    }

    fn off() -> bool {
        *OFF.get_or_init(|| std::env::var("DUCTBENCH_TEAM_GOVERNOR").is_ok_and(|v| v == "off"))
    }

    /// The team size to use now for a pass that asks for `requested` threads: 1 during a solo
    /// period, else `requested`.
    pub fn effective(requested: usize) -> usize {
        if requested <= 1 || off() {
            return requested.max(1);
        }
        if now_ns() < SOLO_UNTIL.load(Ordering::Relaxed) {
            1
        } else {
            requested
        }
    }

    /// Solo periods entered since the process started.
    pub fn solo_periods() -> u64 {
        SOLO_PERIODS.load(Ordering::Relaxed)
    }

    /// One pooled pass of `threads` threads took `pass_ns`; its caller computed `busy_ns`,
    /// `share` of the pass's work (`1 / threads` for an even split).
    pub(crate) fn record(threads: usize, pass_ns: u64, busy_ns: u64, share: f64) {
        if off() {
            return;
        }
        // One thread alone: `busy / share`, times (t + 1) / 2t for the threads slowing each
        // other (so an even split is judged against (t + 1) / 2 times the caller's share). A
        // caller that did almost nothing was itself kept off its core: the team helped.
        let t = threads as f64;
        let share = share.max(0.5 / t);
        let est = (busy_ns as f64 / share * (t + 1.0) / (2.0 * t)) as u64 + SLACK_NS;
        let n = PASSES.fetch_add(1, Ordering::Relaxed) + 1;
        let t = PASS_NS.fetch_add(pass_ns, Ordering::Relaxed) + pass_ns;
        let e = SOLO_EST_NS.fetch_add(est, Ordering::Relaxed) + est;
        if (n < WINDOW_PASSES || t < WINDOW_NS) && t < WINDOW_LONG_NS {
            return;
        }
        // Close the window (a concurrent pass may land in either window: the decision is a
        // speed heuristic, never a number of the results).
        PASSES.store(0, Ordering::Relaxed);
        PASS_NS.store(0, Ordering::Relaxed);
        SOLO_EST_NS.store(0, Ordering::Relaxed);
        if t > e {
            let ms = SOLO_MS.load(Ordering::Relaxed);
            SOLO_UNTIL.store(now_ns() + ms * 1_000_000, Ordering::Relaxed);
            SOLO_MS.store((ms * 2).min(SOLO_MAX_MS), Ordering::Relaxed);
            SOLO_PERIODS.fetch_add(1, Ordering::Relaxed);
        } else {
            SOLO_MS.store(SOLO_MIN_MS, Ordering::Relaxed);
        }
    }
}

/// Calls `f(row, values)` for every `row_len`-value row of `data` on a team of `threads`
/// (rows split in contiguous pieces). For per-row work with no shared state (a row's own random
/// stream), so the team size changes no value.
///
/// # Panics
/// If `data.len()` is not a multiple of `row_len` (0 counts as 1).
pub(crate) fn for_each_row<T, F>(threads: usize, data: &mut [T], row_len: usize, f: F)
where
    T: Send,
    F: Fn(usize, &mut [T]) + Sync,
{
    let row_len = row_len.max(1);
    assert!(data.len().is_multiple_of(row_len), "data is not whole rows");
    let rows = data.len() / row_len;
    struct Base<T>(*mut T);
    // SAFETY: each thread forms slices of its own rows only.
    unsafe impl<T: Send> Sync for Base<T> {}
    let base = Base(data.as_mut_ptr());
    let base = &base;
    let t = governor::effective(threads.min(rows).max(1));
    team(t, |tid, _| {
        let (r0, r1) = split(rows, t, tid, 1);
        for r in r0..r1 {
            // SAFETY: row `r` is inside `data` and belongs to this thread alone.
            let row = unsafe { std::slice::from_raw_parts_mut(base.0.add(r * row_len), row_len) };
            f(r, row);
        }
    });
}

/// Pieces of `0..n` for `threads` threads that take them in turn from a shared counter
/// ("guided" scheduling), as `(start, len)` in order: each `remaining / 2·threads`, clamped to
/// `[least, most]` (`least` lowered to `n / threads` for a small `n`, so it still splits) and
/// rounded up to a multiple of `align` unless that passes `most` (the last piece takes what is
/// left). A thread that a busy machine slows takes fewer pieces; the pieces shrink towards the
/// end, so the threads finish close together.
pub(crate) fn guided_pieces(
    n: usize,
    threads: usize,
    least: usize,
    most: usize,
    align: usize,
) -> Vec<(usize, usize)> {
    let t = threads.max(1);
    let align = align.max(1);
    let most = most.max(1);
    let least = least.min(n.div_ceil(t)).clamp(1, most);
    let mut pieces = Vec::new();
    let mut start = 0;
    while start < n {
        let left = n - start;
        let c = ((left / (2 * t)).clamp(least, most).div_ceil(align) * align)
            .min(most)
            .min(left);
        pieces.push((start, c));
        start += c;
    }
    pieces
}

/// Pieces of work `(start, len)` handed out in order to whichever thread of a team asks next.
pub(crate) struct Pieces {
    pieces: Vec<(usize, usize)>,
    next: AtomicUsize,
}

impl Pieces {
    /// Hands out `pieces` in this order.
    pub(crate) fn new(pieces: Vec<(usize, usize)>) -> Self {
        Pieces {
            pieces,
            next: AtomicUsize::new(0),
        }
    }

    /// Runs `f(next)` on team thread `tid`, `next` answering the index of the next unclaimed
    /// piece (`None` when all are taken); thread 0 then tells the governor its share of the
    /// work ([`note_caller_share`]).
    pub(crate) fn take_indexed(&self, tid: usize, f: impl FnOnce(&dyn Fn() -> Option<usize>)) {
        let mine = Cell::new(0);
        f(&|| {
            let i = self.next.fetch_add(1, Ordering::Relaxed);
            let &(_, len) = self.pieces.get(i)?;
            mine.set(mine.get() + len);
            Some(i)
        });
        if tid == 0 {
            let total = self.pieces.iter().map(|&(_, len)| len).sum();
            note_caller_share(mine.get(), total);
        }
    }

    /// [`Pieces::take_indexed`] handing out the pieces `(start, len)` themselves.
    pub(crate) fn take(&self, tid: usize, f: impl FnOnce(&dyn Fn() -> Option<(usize, usize)>)) {
        self.take_indexed(tid, |next| f(&|| next().map(|i| self.pieces[i])));
    }
}

/// The `part`-th of `parts` contiguous pieces of `0..n`, piece boundaries at multiples of
/// `align` (some pieces may be empty).
pub(crate) fn split(n: usize, parts: usize, part: usize, align: usize) -> (usize, usize) {
    let units = n.div_ceil(align);
    let lo = units * part / parts;
    let hi = units * (part + 1) / parts;
    ((lo * align).min(n), (hi * align).min(n))
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::atomic::AtomicU64;

    /// Guided pieces tile `0..n` in order, never pass `most`, shrink, and keep the alignment
    /// except where `most` or the end cuts a piece.
    #[test]
    fn guided_pieces_tile_the_range_within_their_bounds() {
        for (n, t, least, most, align) in [
            (4096, 2, 48, 512, 6),
            (512, 2, 48, 512, 6),
            (8192, 3, 48, 512, 12),
            (5, 2, 48, 512, 6),
            (3, 2, 48, 3, 6),
            (4096, 2, 32, 512, 4),
            (1, 4, 32, 512, 4),
        ] {
            let p = guided_pieces(n, t, least, most, align);
            let mut at = 0;
            for &(start, len) in &p {
                assert_eq!(start, at, "{n} {t}: {p:?}");
                assert!(len > 0 && len <= most, "{n} {t}: {p:?}");
                at += len;
            }
            assert_eq!(at, n, "{n} {t}: {p:?}");
            assert!(p.windows(2).all(|w| w[1].1 <= w[0].1), "{n} {t}: {p:?}");
            for &(_, len) in &p[..p.len() - 1] {
                assert!(len % align == 0 || len == most, "{n} {t}: {p:?}");
            }
            if n >= 2 * align.max(least) {
                assert!(p.len() >= t, "{n} {t}: {p:?}");
            }
        }
        assert_eq!(guided_pieces(4096, 2, 48, 512, 6)[0], (0, 512));
    }

    /// `for_each_row` hands every row, with its index, to exactly one call, for teams larger
    /// and smaller than the row count.
    #[test]
    fn for_each_row_visits_every_row_once() {
        for threads in 1..=4 {
            for rows in [0usize, 1, 3, 10] {
                let mut data = vec![0u32; rows * 3];
                for_each_row(threads, &mut data, 3, |r, row| {
                    for (j, x) in row.iter_mut().enumerate() {
                        *x += 1 + (r * 3 + j) as u32;
                    }
                });
                let want: Vec<u32> = (1..=rows as u32 * 3).collect();
                assert_eq!(data, want, "{threads} threads, {rows} rows");
            }
        }
    }

    /// Every `tid` runs exactly once per team, back to back, after idle gaps (workers asleep),
    /// with the team size changing, and from two OS threads at once (one falls back to
    /// scoped threads).
    #[test]
    fn each_tid_runs_once_per_team() {
        let check = |rounds: u64| {
            for r in 0..rounds {
                let threads = 1 + (r % 3) as usize;
                let hits: Vec<AtomicU64> = (0..threads).map(|_| AtomicU64::new(0)).collect();
                team(threads, |tid, bar| {
                    bar.wait();
                    hits[tid].fetch_add(1, Ordering::SeqCst);
                });
                assert!(
                    hits.iter().all(|h| h.load(Ordering::SeqCst) == 1),
                    "round {r}"
                );
                if r % 50 == 0 {
                    std::thread::sleep(std::time::Duration::from_millis(2));
                }
            }
        };
        check(300);
        std::thread::scope(|s| {
            s.spawn(|| check(300));
            check(300);
        });
    }

    #[test]
    fn a_panicking_worker_panics_the_caller() {
        let r = std::panic::catch_unwind(|| {
            team(2, |tid, _| {
                if tid == 1 {
                    panic!("worker fails");
                }
            })
        });
        assert!(r.is_err());
        // With its own payload (a typed one survives), when both threads fail too; and no
        // stale failure is left for the next team.
        for both in [false, true] {
            let r = std::panic::catch_unwind(|| {
                team(2, |tid, _| {
                    if tid == 1 {
                        std::panic::panic_any(41u32 + tid as u32);
                    }
                    if both {
                        std::panic::panic_any(7u32);
                    }
                })
            });
            let p = r.expect_err("the team fails");
            let v = *p.downcast::<u32>().expect("a u32 payload");
            assert!(v == 42 || (both && v == 7), "{v}");
            team(2, |_, _| {});
        }
        // The pool still works afterwards.
        let n = AtomicU64::new(0);
        team(2, |_, _| {
            n.fetch_add(1, Ordering::SeqCst);
        });
        assert_eq!(n.load(Ordering::SeqCst), 2);
    }

    /// A team slower than its one-thread estimate over a window starts a solo period:
    /// `effective` answers 1 until it ends.
    #[test]
    fn a_slow_team_goes_solo_for_a_while() {
        if std::env::var("DUCTBENCH_TEAM_GOVERNOR").is_ok_and(|v| v == "off") {
            return;
        }
        let before = governor::solo_periods();
        for _ in 0..16 {
            // 10 ms passes whose caller computed 1 ms: one thread alone would take 2 ms at most.
            governor::record(2, 10_000_000, 1_000_000, 0.5);
        }
        assert!(governor::solo_periods() > before);
        assert_eq!(governor::effective(2), 1);
        assert_eq!(governor::effective(1), 1);
    }

    /// Where the caller did most of a pass's pieces, its time over its share estimates one
    /// thread alone: a pass not faster than that goes solo, though an even split's rule
    /// (1.5× the caller's time) would have kept the team.
    #[test]
    fn a_team_whose_caller_did_most_pieces_goes_solo() {
        if std::env::var("DUCTBENCH_TEAM_GOVERNOR").is_ok_and(|v| v == "off") {
            return;
        }
        let before = governor::solo_periods();
        for _ in 0..64 {
            // 10 ms passes whose caller computed 9 ms, 90 % of the work: one thread alone
            // would take 10 ms, two that slow each other 7.5 ms.
            governor::record(2, 10_000_000, 9_000_000, 0.9);
        }
        assert!(governor::solo_periods() > before);
    }

    /// A thread that panics before a barrier the others wait at fails the team (the caller
    /// panics) instead of hanging it; on the pool and on scoped threads, whichever thread
    /// fails. The team runs on a helper thread so a regression fails here by timeout.
    #[test]
    fn a_panic_before_a_barrier_does_not_hang_the_team() {
        for failing in 0..3usize {
            let (tx, rx) = std::sync::mpsc::channel();
            std::thread::spawn(move || {
                let r = std::panic::catch_unwind(|| {
                    team(3, |tid, bar| {
                        if tid == failing {
                            panic!("job {tid} fails before the barrier");
                        }
                        bar.wait();
                        bar.wait();
                    })
                });
                let _ = tx.send(r.is_err());
            });
            let got = rx.recv_timeout(std::time::Duration::from_secs(20));
            assert_eq!(
                got,
                Ok(true),
                "failing tid {failing}: the team hung or did not fail"
            );
        }
        // The pool still works afterwards.
        let n = AtomicU64::new(0);
        team(3, |_, bar| {
            bar.wait();
            n.fetch_add(1, Ordering::SeqCst);
        });
        assert_eq!(n.load(Ordering::SeqCst), 3);
    }
}
