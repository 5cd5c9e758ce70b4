//! A tiny fork-join team on `std::thread::scope` with a spinning barrier.
//!
//! Threads only ever split *independent* outputs (rows of a product, or output features of a
//! weight gradient), so the team size never changes a number.

use std::sync::atomic::{AtomicUsize, Ordering};

/// A reusable barrier for a fixed number of threads: spins briefly, then yields.
pub(crate) struct SpinBarrier {
    n: usize,
    count: AtomicUsize,
    generation: AtomicUsize,
}

impl SpinBarrier {
    pub(crate) fn new(n: usize) -> Self {
        SpinBarrier {
            n,
            count: AtomicUsize::new(0),
            generation: AtomicUsize::new(0),
        }
    }

    /// Blocks until all `n` threads have called `wait` (for this generation).
    pub(crate) fn wait(&self) {
        if self.n <= 1 {
            return;
        }
        let gen = self.generation.load(Ordering::Acquire);
        if self.count.fetch_add(1, Ordering::AcqRel) + 1 == self.n {
            self.count.store(0, Ordering::Relaxed);
            self.generation.fetch_add(1, Ordering::Release);
        } else {
            let mut spins = 0u32;
            while self.generation.load(Ordering::Acquire) == gen {
                if spins < 2000 {
                    std::hint::spin_loop();
                    spins += 1;
                } else {
                    std::thread::yield_now();
                }
            }
        }
    }
}

/// Runs `f(tid, barrier)` on `threads` threads (the caller is thread 0) and waits for all.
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
    std::thread::scope(|s| {
        for tid in 1..threads {
            let f = &f;
            let barrier = &barrier;
            s.spawn(move || f(tid, barrier));
        }
        f(0, &barrier);
    });
}

/// The `part`-th of `parts` contiguous pieces of `0..n`, piece boundaries at multiples of
/// `align` (some pieces may be empty).
pub(crate) fn split(n: usize, parts: usize, part: usize, align: usize) -> (usize, usize) {
    let units = n.div_ceil(align);
    let lo = units * part / parts;
    let hi = units * (part + 1) / parts;
    ((lo * align).min(n), (hi * align).min(n))
}
