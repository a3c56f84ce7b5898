//! A cluster on loopback, as the SLURM pilot (`deploy/slurm/pilot.sbatch.in`) runs one: a
//! `sweep coordinator` and several `sweep worker` processes, then the faults clusters bring.
//!
//! Workers are killed with SIGKILL in the middle of their leases, one is frozen with SIGSTOP
//! past its lease's time-to-live and thawed (its late result must be dropped: its points were
//! re-leased), and the coordinator itself is killed with SIGKILL and restarted on the same
//! address. At the end every point of the grid must be in the results exactly once.

use std::io::{BufRead, BufReader};
use std::net::TcpListener;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

const SWEEP: &str = env!("CARGO_BIN_EXE_sweep");

/// 2 models × 4 × 5 × 5 × 600 = 120,000 points: a few leases of up to 8,192 points per worker,
/// each held `HOLD_MS` (the worker's fault-injection knob), so the run lasts long enough for
/// the faults while computing in well under a second.
const GRID: &str = "name: cluster-faults
models: [meanfield, meanfield_ext]
grid:
  P_over_Pstar: {logspace: [-7, -3, 4]}
  b_tilde: [1.0, 2.0, 3.5, 5.0, 8.0]
  delta_L: [0.5, 0.7, 0.9, 1.2, 1.5]
  I: {logspace: [-4, 0, 600]}
";
const LEASE_TTL_MS: u64 = 1500;
const HOLD_MS: u64 = 1200;

fn free_port() -> u16 {
    TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

struct Proc {
    name: String,
    child: Child,
}

impl Proc {
    fn signal(&self, sig: libc::c_int) {
        // SAFETY: sending a signal to our own child process.
        let r = unsafe { libc::kill(self.child.id() as libc::pid_t, sig) };
        assert_eq!(r, 0, "kill({}, {sig})", self.name);
    }
    fn wait_timeout(&mut self, t: Duration) -> Option<std::process::ExitStatus> {
        let start = Instant::now();
        while start.elapsed() < t {
            if let Some(s) = self.child.try_wait().unwrap() {
                return Some(s);
            }
            std::thread::sleep(Duration::from_millis(50));
        }
        None
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        // Never leave processes behind when an assertion fails.
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn coordinator(port: u16, grid: &Path, out: &Path, log: &Path) -> Proc {
    let child = Command::new(SWEEP)
        .args(["coordinator", "--listen", &format!("127.0.0.1:{port}")])
        .arg("--submit")
        .arg(grid)
        .arg("--out")
        .arg(out)
        .args([
            "--lease-ttl-ms",
            &LEASE_TTL_MS.to_string(),
            "--flush-ms",
            "200",
            "--exit-when-done",
        ])
        .stdout(Stdio::null())
        .stderr(std::fs::File::create(log).unwrap())
        .spawn()
        .expect("start sweep coordinator");
    Proc {
        name: "coordinator".into(),
        child,
    }
}

fn worker(k: usize, port: u16, log_dir: &Path) -> Proc {
    let child = Command::new(SWEEP)
        .args([
            "worker",
            "--coordinator",
            &format!("http://127.0.0.1:{port}"),
        ])
        .args([
            "--slots",
            "1",
            "--patience-s",
            "30",
            "--hold-ms",
            &HOLD_MS.to_string(),
        ])
        .stdout(Stdio::null())
        .stderr(std::fs::File::create(log_dir.join(format!("worker{k}.log"))).unwrap())
        .spawn()
        .expect("start sweep worker");
    Proc {
        name: format!("worker{k}"),
        child,
    }
}

/// `sweep status --json` of the coordinator, or None while it is unreachable.
fn status(port: u16) -> Option<serde_json::Value> {
    let out = Command::new(SWEEP)
        .args([
            "status",
            "--json",
            "--coordinator",
            &format!("http://127.0.0.1:{port}"),
        ])
        .output()
        .ok()?;
    if !out.status.success() {
        return None;
    }
    serde_json::from_slice(&out.stdout).ok()
}

fn sweep_field(st: &serde_json::Value, key: &str) -> u64 {
    st["sweeps"][0][key].as_u64().unwrap_or(0)
}

fn wait_for(what: &str, timeout: Duration, mut f: impl FnMut() -> bool) {
    let start = Instant::now();
    while !f() {
        assert!(
            start.elapsed() < timeout,
            "timed out after {timeout:?} waiting for {what}"
        );
        std::thread::sleep(Duration::from_millis(100));
    }
}

fn logs(dir: &Path) -> String {
    let mut s = String::new();
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.extension().is_some_and(|x| x == "log") {
            s += &format!("--- {}\n", p.display());
            for l in BufReader::new(std::fs::File::open(&p).unwrap())
                .lines()
                .map_while(Result::ok)
                .take(40)
            {
                s += &l;
                s.push('\n');
            }
        }
    }
    s
}

#[test]
fn every_point_exactly_once_through_kills_freezes_and_a_coordinator_restart() {
    let t0 = Instant::now();
    let dir = tempfile::tempdir().unwrap();
    let grid_path = dir.path().join("grid.yaml");
    std::fs::write(&grid_path, GRID).unwrap();
    let out: PathBuf = dir.path().join("results");
    let port = free_port();

    let mut coord = coordinator(port, &grid_path, &out, &dir.path().join("coordinator1.log"));
    let mut workers: Vec<Proc> = (0..3).map(|k| worker(k, port, dir.path())).collect();
    let total = sweep_grid::Grid::from_file(&grid_path).unwrap().len();
    assert_eq!(total, 120_000);

    // Work is flowing: some results are in.
    wait_for("the first results", Duration::from_secs(20), || {
        status(port).is_some_and(|s| sweep_field(&s, "done") > 0)
    });

    // 1. SIGKILL a worker in the middle of its lease (it holds one for HOLD_MS of every
    //    lease), and start a replacement.
    wait_for("worker0 to hold a lease", Duration::from_secs(10), || {
        status(port).is_some_and(|s| sweep_field(&s, "leases") >= 1)
    });
    workers[0].signal(libc::SIGKILL);
    workers.push(worker(3, port, dir.path()));

    // 2. SIGSTOP a worker past its lease's time-to-live, then SIGCONT it: its lease expires,
    //    the points are leased to others, and the late result it sends when thawed is dropped.
    workers[1].signal(libc::SIGSTOP);
    std::thread::sleep(Duration::from_millis(3 * LEASE_TTL_MS));
    let before_restart = status(port).expect("coordinator status");
    workers[1].signal(libc::SIGCONT);
    assert!(
        sweep_field(&before_restart, "lost_leases") >= 1,
        "a killed or frozen worker's lease must expire: {before_restart}"
    );
    assert!(
        sweep_field(&before_restart, "done") < total,
        "the faults must happen while points remain: {before_restart}"
    );
    std::thread::sleep(Duration::from_millis(500));

    // 3. SIGKILL the coordinator (buffered results are lost, published part files stay) and
    //    restart it on the same address: it reconciles with the part files, the workers
    //    reconnect, and the sweep finishes.
    coord.signal(libc::SIGKILL);
    coord
        .wait_timeout(Duration::from_secs(5))
        .expect("coordinator killed");
    let on_disk = count_rows(&out);
    assert!(
        on_disk < total,
        "points must remain after the restart ({on_disk} on disk)"
    );
    eprintln!(
        "before the coordinator restart: {} of {total} done, {} leases lost, {on_disk} rows on disk",
        sweep_field(&before_restart, "done"),
        sweep_field(&before_restart, "lost_leases")
    );
    let mut coord = coordinator(port, &grid_path, &out, &dir.path().join("coordinator2.log"));
    let status2 = coord.wait_timeout(Duration::from_secs(45));
    let status2 = status2.unwrap_or_else(|| {
        panic!(
            "the restarted coordinator did not finish\n{}",
            logs(dir.path())
        )
    });
    assert!(
        status2.success(),
        "restarted coordinator: {status2}\n{}",
        logs(dir.path())
    );
    for w in &mut workers[1..] {
        assert!(
            w.wait_timeout(Duration::from_secs(10)).is_some(),
            "{} did not exit after the sweep",
            w.name
        );
    }

    // Every point exactly once, with the id the grid gives it.
    let grid = sweep_grid::Grid::from_file(&grid_path).unwrap();
    let mut seen = vec![false; total as usize];
    let mut rows = 0u64;
    for f in sweep_store::list_parts(&out).unwrap() {
        let k = sweep_store::read_keys(&f).unwrap();
        for r in 0..k.point_id.len() {
            rows += 1;
            let p = grid
                .find(
                    k.model[r],
                    k.p_over_pstar[r],
                    k.b_tilde[r],
                    k.delta_l[r],
                    k.i[r],
                )
                .expect("a row outside the grid");
            assert_eq!(grid.point_id(&p).0, k.point_id[r], "row with a foreign id");
            assert!(
                !seen[p.index as usize],
                "point {} is in the results twice",
                p.index
            );
            seen[p.index as usize] = true;
        }
    }
    assert_eq!(
        rows, total,
        "every point exactly once: {rows} rows for {total} points"
    );
    assert!(seen.iter().all(|&s| s));
    assert!(
        t0.elapsed() < Duration::from_secs(60),
        "took {:?}",
        t0.elapsed()
    );
}

fn count_rows(out: &Path) -> u64 {
    sweep_store::list_parts(out)
        .unwrap()
        .iter()
        .map(|f| sweep_store::read_file_meta(f).unwrap().rows)
        .sum()
}
