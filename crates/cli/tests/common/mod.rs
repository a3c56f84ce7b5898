//! Helpers shared by the end-to-end tests that drive the built `sweep` binary: grids, the
//! exactly-once check on the Parquet parts, child processes killed on drop, the coordinator's
//! URL from its first line.
#![allow(dead_code)] // each test crate uses its own subset

use std::collections::HashSet;
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};
use sweep_grid::Grid;

pub const BIN: &str = env!("CARGO_BIN_EXE_sweep");

/// 2 × 3 × 2 × 40 = 480 mean-field points.
pub fn grid_text(name: &str, n_i: usize) -> String {
    format!(
        "name: {name}\nmodels: [meanfield]\ngrid:\n  P_over_Pstar: {{logspace: [-6, -4, 2]}}\n  b_tilde: [1.0, 3.5, 5.0]\n  delta_L: [0.5, 0.9]\n  I: {{logspace: [-3, 0, {n_i}]}}\noutput: results\n"
    )
}

pub fn write_grid(dir: &Path, name: &str, n_i: usize) -> PathBuf {
    let p = dir.join(format!("{name}.yaml"));
    std::fs::write(&p, grid_text(name, n_i)).unwrap();
    p
}

/// Every row's point id under `out` (and checks no staging file leaked into the dataset).
pub fn stored_ids(out: &Path) -> Vec<String> {
    let mut ids = Vec::new();
    for f in sweep_store::list_parts(out).unwrap() {
        let (_, rows) = sweep_store::read_rows(&f).unwrap();
        for r in rows {
            assert_eq!(r.status, "ok", "{r:?}");
            assert!(r.mu.is_some_and(f64::is_finite) && r.phi.is_some_and(f64::is_finite));
            ids.push(r.point_id);
        }
    }
    for e in std::fs::read_dir(out).unwrap() {
        let n = e.unwrap().file_name().to_string_lossy().to_string();
        assert!(
            n.starts_with("part-") && n.ends_with(".parquet"),
            "unexpected file {n} in the dataset"
        );
    }
    ids
}

/// Asserts every point of the grid has exactly one row.
pub fn assert_exactly_once(grid: &Path, out: &Path) {
    let g = Grid::from_file(grid).unwrap();
    let ids = stored_ids(out);
    let distinct: HashSet<&String> = ids.iter().collect();
    assert_eq!(ids.len() as u64, g.len(), "rows");
    assert_eq!(distinct.len() as u64, g.len(), "distinct ids");
    let want: HashSet<String> = g.iter().map(|p| g.point_id(&p).to_hex()).collect();
    assert!(
        distinct.iter().all(|i| want.contains(*i)),
        "every stored id is a point of the grid"
    );
}

pub fn run(args: &[&str], dir: &Path, envs: &[(&str, &str)]) -> Output {
    let mut c = Command::new(BIN);
    c.args(args).current_dir(dir).env_remove("SWEEP_TOKEN");
    for (k, v) in envs {
        c.env(k, v);
    }
    c.output().unwrap()
}

pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// A child process killed on drop, so a failing test leaves nothing running.
pub struct Proc(pub Child);

impl Drop for Proc {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// Starts `sweep coordinator` and returns it with its URL (read from its first stdout line).
pub fn coordinator(dir: &Path, extra: &[&str], envs: &[(&str, &str)]) -> (Proc, String) {
    let mut c = Command::new(BIN);
    c.arg("coordinator")
        .args(extra)
        .current_dir(dir)
        .env_remove("SWEEP_TOKEN")
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    for (k, v) in envs {
        c.env(k, v);
    }
    let mut child = c.spawn().unwrap();
    let stdout = child.stdout.take().unwrap();
    let mut line = String::new();
    BufReader::new(stdout).read_line(&mut line).unwrap();
    let url = line
        .trim()
        .strip_prefix("coordinator listening on ")
        .unwrap_or_else(|| panic!("unexpected coordinator output {line:?}"))
        .to_string();
    (Proc(child), url)
}

pub fn worker(dir: &Path, url: &str, extra: &[&str]) -> Proc {
    spawn_worker(dir, url, extra, Stdio::null())
}

/// `sweep worker` with one slot and a 20 s connect patience, its stderr sent to `stderr`.
pub fn spawn_worker(dir: &Path, url: &str, extra: &[&str], stderr: Stdio) -> Proc {
    Proc(
        Command::new(BIN)
            .args(["worker", "--coordinator", url, "--slots", "1"])
            .args(["--patience-s", "20"])
            .args(extra)
            .current_dir(dir)
            .env_remove("SWEEP_TOKEN")
            .stdout(Stdio::null())
            .stderr(stderr)
            .spawn()
            .unwrap(),
    )
}

/// Waits for a process to exit (panics after `limit`); returns success, elapsed time and stderr.
pub fn wait_exit(p: &mut Proc, limit: Duration) -> (bool, Duration, String) {
    let t0 = Instant::now();
    loop {
        if let Some(st) = p.0.try_wait().unwrap() {
            let mut err = String::new();
            if let Some(mut e) = p.0.stderr.take() {
                use std::io::Read;
                let _ = e.read_to_string(&mut err);
            }
            return (st.success(), t0.elapsed(), err);
        }
        assert!(
            t0.elapsed() < limit,
            "process did not finish within {limit:?}"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
}

pub fn status_json(dir: &Path, url: &str) -> serde_json::Value {
    let o = run(&["status", "--coordinator", url, "--json"], dir, &[]);
    assert!(o.status.success(), "{}", stderr(&o));
    serde_json::from_slice(&o.stdout).unwrap()
}

/// Asserts a client run failed cleanly: non-zero exit, no panic, `want` in its stderr.
pub fn assert_clean_failure(o: &Output, want: &str) {
    let e = stderr(o);
    assert!(!o.status.success(), "expected a failure, got success: {e}");
    // A panic exits 101 and prints "panicked at"; a handled error exits 1 (anyhow in main).
    assert_ne!(o.status.code(), Some(101), "panicked: {e}");
    assert!(!e.contains("panicked"), "panicked: {e}");
    assert!(e.contains(want), "stderr lacks {want:?}: {e}");
}
