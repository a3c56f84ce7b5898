//! The synchronisation of the thread team that steps the subdomains.
//!
//! A step of the engine ends at one barrier (forces and the next step's drift → wall-force
//! sums, ghost states and the rebuild test), and a rebuild adds two. At a few thousand grains a
//! step takes 0.1–1 ms, so a barrier that puts threads to sleep (futex wake-ups cost tens of µs
//! under a hypervisor) would eat the second core's gain: the team spins, and falls back to
//! yielding so that an oversubscribed machine (tests running in parallel) still makes
//! progress.
//!
//! # Affinity
//!
//! A team in lockstep must not have two members on one CPU: each would spin out its
//! `SPINS_BEFORE_YIELD` while the other cannot run, about 0.2 ms a step instead of ~90 µs of
//! work. Left to the scheduler, that happens for a few to a few tens of steps at a time (a
//! woken worker placed on its waker's CPU until the next balancing tick; a member moved while
//! another task held its CPU): per-thread timers saw waits of ~570 µs at every other step in
//! such stretches (`docs/dem.md`, "Performance", tenth session). So when the team has exactly
//! as many members as the process may use CPUs, each member is pinned to one of them
//! ([`pinning_plan`]); then the engine owns the CPUs it was given, and no other engine of the
//! same process can lose by it. A team smaller than the allowed set (a large node shared by
//! several workers) or larger (tests oversubscribing a laptop) is left to the scheduler.

use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

/// Spins before yielding: 16,384 `pause`s, ~180 µs on the development machine (its `pause`
/// takes ~11 ns). Longer than the waits of nearly every step on the benchmark cell (p99 of the
/// step's meeting 9–22 µs), so a member only yields when the other was descheduled; the
/// members of a team are pinned to distinct CPUs where they can be (module docs,
/// "Affinity"), so that spin is not paid twice a step by two members sharing one CPU.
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

/// The CPUs to pin a team of `team` members to, member k to the k-th: the `allowed` CPUs
/// (the process's affinity mask, in increasing order) when there are exactly `team` of them,
/// else none (module docs, "Affinity"). A team of one needs no pinning.
pub(crate) fn pinning_plan(allowed: &[usize], team: usize) -> Option<Vec<usize>> {
    (team > 1 && allowed.len() == team).then(|| allowed.to_vec())
}

/// The CPUs this thread may run on (its affinity mask), increasing; empty when unknown.
#[cfg(target_os = "linux")]
pub(crate) fn allowed_cpus() -> Vec<usize> {
    // SAFETY: `cpu_set_t` is plain bits (all zero is the empty set); `sched_getaffinity`
    // writes at most `size_of::<cpu_set_t>()` bytes into it, and `CPU_ISSET` reads it.
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        if libc::sched_getaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &mut set) != 0 {
            return Vec::new();
        }
        (0..libc::CPU_SETSIZE as usize)
            .filter(|&c| libc::CPU_ISSET(c, &set))
            .collect()
    }
}

/// The CPUs this thread may run on: unknown off Linux (no pinning).
#[cfg(not(target_os = "linux"))]
pub(crate) fn allowed_cpus() -> Vec<usize> {
    Vec::new()
}

/// Pins the calling thread to `cpu`; `false` when the system refused (pinning is only an
/// optimisation: the team runs correctly anywhere).
#[cfg(target_os = "linux")]
pub(crate) fn pin_current_thread(cpu: usize) -> bool {
    if cpu >= libc::CPU_SETSIZE as usize {
        return false;
    }
    // SAFETY: as in `allowed_cpus`; `cpu` is below CPU_SETSIZE, so `CPU_SET` stays in the set.
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        libc::CPU_SET(cpu, &mut set);
        libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set) == 0
    }
}

/// Pins the calling thread: not supported off Linux.
#[cfg(not(target_os = "linux"))]
pub(crate) fn pin_current_thread(_cpu: usize) -> bool {
    false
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
    fn a_team_is_pinned_only_when_it_has_the_allowed_cpus_to_itself() {
        assert_eq!(pinning_plan(&[0, 1], 2), Some(vec![0, 1]));
        assert_eq!(pinning_plan(&[2, 5, 7], 3), Some(vec![2, 5, 7]));
        // A node shared with other workers, an oversubscribed laptop, a team of one, no mask.
        assert_eq!(pinning_plan(&[0, 1, 2, 3], 2), None);
        assert_eq!(pinning_plan(&[0, 1], 3), None);
        assert_eq!(pinning_plan(&[4], 1), None);
        assert_eq!(pinning_plan(&[], 2), None);
    }

    #[cfg(target_os = "linux")]
    #[test]
    fn a_pinned_thread_runs_only_on_its_cpu() {
        let allowed = allowed_cpus();
        assert!(
            !allowed.is_empty(),
            "the affinity mask is readable on Linux"
        );
        let cpu = *allowed.last().unwrap();
        // A thread of its own: pinning the test harness's thread would outlive the test.
        let seen = std::thread::spawn(move || {
            assert!(pin_current_thread(cpu));
            allowed_cpus()
        })
        .join()
        .unwrap();
        assert_eq!(seen, vec![cpu]);
        assert!(!pin_current_thread(usize::MAX));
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
