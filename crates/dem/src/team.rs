//! The synchronisation of the thread team that steps the subdomains.
//!
//! A step of the engine ends at one barrier (forces and the next step's drift → wall-force
//! sums, ghost states and the rebuild test), and a rebuild adds two. At a few thousand grains a
//! step takes 0.1–1 ms, so a barrier that puts threads to sleep (futex wake-ups cost tens of µs
//! under a hypervisor) would eat the second core's gain: the team spins, and falls back to
//! yielding so that an oversubscribed machine (tests running in parallel) still makes
//! progress.

use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

/// Spins before yielding (a few µs): longer than a typical phase imbalance on the benchmark
/// cell, short enough that two members placed on one core by the scheduler lose little.
const SPINS_BEFORE_YIELD: u32 = 1 << 14;

/// A reusable barrier for a fixed team, with an abort flag so that a panicking member does not
/// leave the others waiting forever.
pub(crate) struct SpinBarrier {
    n: usize,
    count: AtomicUsize,
    generation: AtomicUsize,
    aborted: AtomicBool,
}

impl SpinBarrier {
    pub(crate) fn new(n: usize) -> Self {
        SpinBarrier {
            n: n.max(1),
            count: AtomicUsize::new(0),
            generation: AtomicUsize::new(0),
            aborted: AtomicBool::new(false),
        }
    }

    /// Waits for the whole team. Returns `false` when the barrier was aborted (the caller must
    /// stop); everything written by any member before its `wait` is visible after it.
    pub(crate) fn wait(&self) -> bool {
        if self.n == 1 {
            return !self.aborted.load(Ordering::Relaxed);
        }
        let gen = self.generation.load(Ordering::Acquire);
        if self.count.fetch_add(1, Ordering::AcqRel) + 1 == self.n {
            self.count.store(0, Ordering::Relaxed);
            self.generation.fetch_add(1, Ordering::Release);
            return !self.aborted.load(Ordering::Acquire);
        }
        let mut spins = 0u32;
        while self.generation.load(Ordering::Acquire) == gen {
            if self.aborted.load(Ordering::Acquire) {
                return false;
            }
            if spins < SPINS_BEFORE_YIELD {
                spins += 1;
                std::hint::spin_loop();
            } else {
                std::thread::yield_now();
            }
        }
        !self.aborted.load(Ordering::Acquire)
    }

    /// Releases every waiting member with `false` (used when a member panics).
    pub(crate) fn abort(&self) {
        self.aborted.store(true, Ordering::Release);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::atomic::AtomicU64;

    #[test]
    fn every_member_sees_the_writes_of_the_phase_before() {
        let n = 3;
        let b = SpinBarrier::new(n);
        let cells: Vec<AtomicU64> = (0..n).map(|_| AtomicU64::new(0)).collect();
        let errors = AtomicUsize::new(0);
        std::thread::scope(|s| {
            for t in 0..n {
                let (b, cells, errors) = (&b, &cells, &errors);
                s.spawn(move || {
                    for round in 1..=200u64 {
                        cells[t].store(round * 10 + t as u64, Ordering::Relaxed);
                        assert!(b.wait());
                        for (u, c) in cells.iter().enumerate() {
                            if c.load(Ordering::Relaxed) != round * 10 + u as u64 {
                                errors.fetch_add(1, Ordering::Relaxed);
                            }
                        }
                        assert!(b.wait());
                    }
                });
            }
        });
        assert_eq!(errors.load(Ordering::Relaxed), 0);
    }

    #[test]
    fn abort_releases_the_waiters() {
        let b = SpinBarrier::new(2);
        std::thread::scope(|s| {
            let h = s.spawn(|| b.wait());
            std::thread::sleep(std::time::Duration::from_millis(20));
            b.abort();
            assert!(!h.join().unwrap());
        });
    }
}
