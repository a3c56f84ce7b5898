//! Worker drain on SIGUSR1 (what SLURM's `--signal=B:USR1@T` delivers before the walltime):
//! the worker takes no new lease, completes the one it holds and exits 0; past
//! `--drain-timeout-s` it hands the rest back instead, at no cost to the points' retry budget.
//! Exact counts from `sweep status --json` and the Parquet parts.

mod common;
use common::{coordinator, spawn_worker, wait_exit, Proc, BIN};
use std::collections::HashSet;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};
use sweep_grid::Grid;

/// 2 × 3 × 2 × 40 = 480 mean-field points.
const GRID: &str = "name: drain\nmodels: [meanfield]\ngrid:\n  P_over_Pstar: {logspace: [-6, -4, 2]}\n  b_tilde: [1.0, 3.5, 5.0]\n  delta_L: [0.5, 0.9]\n  I: {logspace: [-3, 0, 40]}\noutput: results\n";
const TOTAL: u64 = 480;

/// `sweep coordinator` on a free loopback port with the grid submitted; returns it and its URL.
fn drain_coordinator(dir: &Path) -> (Proc, String) {
    std::fs::write(dir.join("drain.yaml"), GRID).unwrap();
    coordinator(
        dir,
        &[
            "--listen",
            "127.0.0.1:0",
            "--submit",
            "drain.yaml",
            "--exit-when-done",
        ],
        &[],
    )
}

/// `sweep worker` with one slot, stderr captured.
fn drain_worker(dir: &Path, url: &str, extra: &[&str]) -> Proc {
    spawn_worker(dir, url, extra, Stdio::piped())
}

fn status(dir: &Path, url: &str) -> serde_json::Value {
    let o = Command::new(BIN)
        .args(["status", "--coordinator", url, "--json"])
        .current_dir(dir)
        .env_remove("SWEEP_TOKEN")
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    serde_json::from_slice(&o.stdout).unwrap()
}

fn field(s: &serde_json::Value, k: &str) -> u64 {
    s["sweeps"][0][k]
        .as_u64()
        .unwrap_or_else(|| panic!("no {k} in {s}"))
}

/// Waits until the worker holds a lease; returns the status then.
fn wait_leased(dir: &Path, url: &str) -> serde_json::Value {
    let t0 = Instant::now();
    loop {
        let s = status(dir, url);
        if field(&s, "in_flight") > 0 {
            return s;
        }
        assert!(t0.elapsed() < Duration::from_secs(20), "never leased: {s}");
        std::thread::sleep(Duration::from_millis(50));
    }
}

fn usr1(p: &Proc) {
    // SAFETY: plain kill(2) of our own child's pid.
    assert_eq!(unsafe { libc::kill(p.0.id() as i32, libc::SIGUSR1) }, 0);
}

/// Every point of the grid has exactly one row under `dir/results`.
fn assert_exactly_once(dir: &Path) {
    let g = Grid::from_file(&dir.join("drain.yaml")).unwrap();
    let mut ids = Vec::new();
    for f in sweep_store::list_parts(&dir.join("results")).unwrap() {
        let (_, rows) = sweep_store::read_rows(&f).unwrap();
        ids.extend(rows.into_iter().map(|r| r.point_id));
    }
    let distinct: HashSet<&String> = ids.iter().collect();
    assert_eq!(ids.len() as u64, TOTAL, "rows");
    assert_eq!(distinct.len() as u64, TOTAL, "distinct ids");
    let want: HashSet<String> = g.iter().map(|p| g.point_id(&p).to_hex()).collect();
    assert!(distinct.iter().all(|i| want.contains(*i)));
}

#[test]
fn sigusr1_completes_the_lease_in_hand_takes_no_new_one_and_exits_0() {
    let dir = tempfile::tempdir().unwrap();
    let (mut c, url) = drain_coordinator(dir.path());
    // One slot, leases of at most 16 points, each held 2.5 s as if its evaluation were slow.
    let hold_ms = 2500u64;
    let mut a = drain_worker(
        dir.path(),
        &url,
        &[
            "--hold-ms",
            &hold_ms.to_string(),
            "--max-points-per-slot",
            "16",
        ],
    );
    let s = wait_leased(dir.path(), &url);
    let leased_at = Instant::now();
    let held = field(&s, "in_flight");
    assert_eq!(held, 16, "the first lease is max-points-per-slot: {s}");
    assert_eq!(field(&s, "done"), 0, "{s}");
    usr1(&a);
    let (ok, waited, err) = wait_exit(&mut a, Duration::from_secs(20));
    assert!(ok, "a drained worker exits 0: {err}");
    assert!(
        err.contains("drained; 16 points in 1 leases"),
        "it completed its one lease: {err}"
    );
    // It waited for the hold (the evaluation in hand) rather than leaving at once.
    assert!(
        leased_at.elapsed() + Duration::from_millis(1000) >= Duration::from_millis(hold_ms),
        "left after {waited:?}, before the lease could be completed"
    );
    let s = status(dir.path(), &url);
    assert_eq!(
        field(&s, "done"),
        held,
        "the drained lease is in the results: {s}"
    );
    assert_eq!(field(&s, "in_flight"), 0, "nothing is left leased: {s}");
    assert_eq!(
        s["workers"][0]["completed"], held,
        "the worker completed exactly its one lease: {s}"
    );
    assert_eq!(field(&s, "failed"), 0, "{s}");
    assert_eq!(field(&s, "lost_leases"), 0, "{s}");

    // Another worker finishes the rest; the drained points are not computed again.
    let _b = drain_worker(dir.path(), &url, &[]);
    let (ok, _, err) = wait_exit(&mut c, Duration::from_secs(60));
    assert!(ok, "{err}");
    assert!(err.contains("480/480 done"), "{err}");
    assert!(err.contains(" 0 failed, 0 leases lost"), "{err}");
    assert_exactly_once(dir.path());
}

#[test]
fn a_drain_past_its_timeout_hands_the_lease_back_at_no_cost() {
    let dir = tempfile::tempdir().unwrap();
    let (mut c, url) = drain_coordinator(dir.path());
    // The held lease would take 10 minutes; the drain allows 1 s.
    let mut a = drain_worker(
        dir.path(),
        &url,
        &[
            "--hold-ms",
            "600000",
            "--max-points-per-slot",
            "16",
            "--drain-timeout-s",
            "1",
        ],
    );
    let s = wait_leased(dir.path(), &url);
    assert_eq!(field(&s, "in_flight"), 16, "{s}");
    usr1(&a);
    let (ok, waited, err) = wait_exit(&mut a, Duration::from_secs(20));
    assert!(ok, "{err}");
    assert!(err.contains("drain timeout after 1s"), "{err}");
    assert!(
        waited >= Duration::from_millis(900),
        "left after {waited:?}, before its drain timeout"
    );
    let s = status(dir.path(), &url);
    assert_eq!(field(&s, "in_flight"), 0, "the lease was handed back: {s}");
    assert_eq!(field(&s, "done"), 0, "{s}");
    assert_eq!(field(&s, "failed"), 0, "handing back is not a failure: {s}");
    assert_eq!(field(&s, "lost_leases"), 0, "handed back, not expired: {s}");
    assert_eq!(s["workers"][0]["completed"], 0, "{s}");

    let _b = drain_worker(dir.path(), &url, &[]);
    let (ok, _, err) = wait_exit(&mut c, Duration::from_secs(60));
    assert!(ok, "{err}");
    assert!(err.contains("480/480 done"), "{err}");
    assert!(err.contains(" 0 failed, 0 leases lost"), "{err}");
    assert_exactly_once(dir.path());
}
