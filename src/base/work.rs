//! Independent jobs on a few threads, results in job order: `map_in_order(n, threads, f)` is
//! `(0..n).map(f)` whatever `threads` is (each job runs once, on some thread; the caller sees
//! the same vector), for work whose result does not depend on where it ran.

use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

/// `(0..n).map(f).collect()`, the jobs taken by `threads` threads (at least 1, at most `n`).
pub fn map_in_order<T: Send>(n: usize, threads: usize, f: impl Fn(usize) -> T + Sync) -> Vec<T> {
    let slots: Vec<Mutex<Option<T>>> = (0..n).map(|_| Mutex::new(None)).collect();
    let next = AtomicUsize::new(0);
    std::thread::scope(|sc| {
        for _ in 0..threads.clamp(1, n.max(1)) {
            sc.spawn(|| loop {
                let i = next.fetch_add(1, Ordering::Relaxed);
                if i >= n {
                    break;
                }
                let r = f(i);
                *slots[i].lock().expect("a job panicked") = Some(r);
            });
        }
    });
    slots
        .into_iter()
        .map(|s| {
            s.into_inner()
                .expect("a job panicked")
                .expect("every job ran")
        })
        .collect()
}

#[cfg(test)]
mod tests {
    #[test]
    fn results_come_in_job_order_for_any_thread_count() {
        let want: Vec<u64> = (0..37).map(|i| i * i).collect();
        for t in [1, 2, 5, 100] {
            assert_eq!(super::map_in_order(37, t, |i| (i * i) as u64), want, "{t}");
        }
        assert!(super::map_in_order(0, 3, |i| i).is_empty());
    }
}
