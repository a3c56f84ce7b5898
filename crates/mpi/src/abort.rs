//! Failure handling: a panic or a machinery error on any rank aborts the whole MPI job with a
//! message naming the rank and the point, instead of leaving the other ranks waiting forever
//! for a message that will never come.
//!
//! Results already published stay valid: part files are atomic (staged, fsynced, renamed by
//! `sweep-store`), so an abort loses at most the outcomes buffered on rank 0 since the last
//! flush, and a rerun recomputes exactly those.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::OnceLock;

/// Exit code of an aborted job (EX_SOFTWARE from sysexits.h).
pub const ABORT_CODE: i32 = 70;

/// The grid index being evaluated on this rank, or `u64::MAX` for none.
static CURRENT: AtomicU64 = AtomicU64::new(u64::MAX);

type Labeler = Box<dyn Fn(u64) -> String + Send + Sync>;
static LABELER: OnceLock<Labeler> = OnceLock::new();
static FAIL_AT: OnceLock<Option<u64>> = OnceLock::new();

/// Record the point this rank is evaluating (read by the panic hook).
pub fn set_current(index: Option<u64>) {
    CURRENT.store(index.unwrap_or(u64::MAX), Ordering::Relaxed);
}

/// The point this rank is evaluating, if any.
pub fn current() -> Option<u64> {
    match CURRENT.load(Ordering::Relaxed) {
        u64::MAX => None,
        i => Some(i),
    }
}

/// How to name a point in messages (its point id); set once per process.
pub fn set_labeler(f: impl Fn(u64) -> String + Send + Sync + 'static) {
    let _ = LABELER.set(Box::new(f));
}

/// "point 3f2a… (grid index 17)", or "no point" when the rank was not evaluating.
pub fn describe_current() -> String {
    describe(current())
}

/// How [`describe_current`] names `index`.
pub fn describe(index: Option<u64>) -> String {
    match index {
        None => "no point (between points)".to_string(),
        Some(i) => match LABELER.get() {
            Some(l) => format!("point {} (grid index {i})", l(i)),
            None => format!("grid index {i}"),
        },
    }
}

/// The grid index at which to inject a panic, from `SWEEP_MPI_FAIL_AT_POINT` (tests of the
/// abort path). Read once.
pub fn injected_failure_at() -> Option<u64> {
    *FAIL_AT.get_or_init(|| {
        std::env::var("SWEEP_MPI_FAIL_AT_POINT")
            .ok()
            .and_then(|v| v.trim().parse().ok())
    })
}

/// Install a panic hook that prints the rank and the point, then calls `MPI_Abort` on
/// `MPI_COMM_WORLD`, which makes `mpirun` kill every rank and exit non-zero.
///
/// The hook may run on a rayon thread inside a DEM evaluation; OpenMPI accepts `MPI_Abort`
/// from any thread, and nothing else is called on MPI from there.
pub fn install_panic_hook(rank: u32) {
    std::panic::set_hook(Box::new(move |info| {
        let msg = info
            .payload()
            .downcast_ref::<&str>()
            .map(|s| s.to_string())
            .or_else(|| info.payload().downcast_ref::<String>().cloned())
            .unwrap_or_else(|| "panic".to_string());
        let loc = info
            .location()
            .map(|l| format!(" at {}:{}", l.file(), l.line()))
            .unwrap_or_default();
        eprintln!(
            "sweep mpi: rank {rank} panicked on {}: {msg}{loc}; aborting the job",
            describe_current()
        );
        abort_world(ABORT_CODE);
    }));
}

/// Print `error` naming this rank and its point, then abort every rank.
pub fn fail(rank: u32, error: &dyn std::fmt::Display) -> ! {
    eprintln!(
        "sweep mpi: rank {rank} failed on {}: {error}; aborting the job",
        describe_current()
    );
    abort_world(ABORT_CODE)
}

fn abort_world(code: i32) -> ! {
    use mpi::topology::Communicator;
    // Only reachable after MPI_Init (the hook is installed after initialisation).
    mpi::topology::SimpleCommunicator::world().abort(code)
}

static DRAIN: AtomicBool = AtomicBool::new(false);

extern "C" fn on_drain_signal(_sig: libc::c_int) {
    // Async-signal-safe: one atomic store.
    DRAIN.store(true, Ordering::Relaxed);
}

/// Treat SIGUSR1 and SIGTERM as "drain": rank 0 hands out no new batch, waits for the batches
/// out, publishes and exits; workers keep evaluating what they hold. SLURM's
/// `--signal=B:USR1@T` (forwarded by the pilot script to `srun`) and `mpirun`, which forwards
/// SIGUSR1 to every rank, deliver it. Installed on every rank, so a worker is not killed by the
/// signal meant for rank 0.
pub fn install_drain_handler() {
    let handler: extern "C" fn(libc::c_int) = on_drain_signal;
    for sig in [libc::SIGUSR1, libc::SIGTERM] {
        // SAFETY: installing a handler that only stores an atomic flag.
        unsafe {
            let mut sa: libc::sigaction = std::mem::zeroed();
            sa.sa_sigaction = handler as libc::sighandler_t;
            sa.sa_flags = libc::SA_RESTART;
            libc::sigemptyset(&mut sa.sa_mask);
            libc::sigaction(sig, &sa, std::ptr::null_mut());
        }
    }
}

/// Whether a drain signal has arrived.
pub fn drain_requested() -> bool {
    DRAIN.load(Ordering::Relaxed)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn current_point_is_described_with_its_label() {
        set_labeler(|i| format!("id{i:04}"));
        assert_eq!(describe(Some(17)), "point id0017 (grid index 17)");
        assert!(describe(None).starts_with("no point"));
    }
}
