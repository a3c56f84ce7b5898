//! The rendered SLURM pilot script itself, run on this machine with stand-ins for `srun` and
//! `scontrol` (no SLURM here): `sweep submit --slurm PROFILE --dry-run` renders it, bash runs
//! it as the batch step of a one-node allocation on loopback, SIGUSR1 (what `--signal=B:USR1@T`
//! delivers before the walltime) makes it drain and call `scontrol requeue`, and running it
//! again — the requeued allocation — finishes the grid with every point exactly once.

use std::path::Path;
use std::process::{Child, Command};
use std::time::{Duration, Instant};

const SWEEP: &str = env!("CARGO_BIN_EXE_sweep");

/// 120,000 mean-field points; the stand-in `srun` adds the worker's `--hold-ms` so the run is
/// slow enough to be interrupted.
const GRID: &str = "name: pilot
models: [meanfield, meanfield_ext]
grid:
  P_over_Pstar: {logspace: [-7, -3, 4]}
  b_tilde: [1.0, 2.0, 3.5, 5.0, 8.0]
  delta_L: [0.5, 0.7, 0.9, 1.2, 1.5]
  I: {logspace: [-4, 0, 600]}
";

/// `srun CMD...`: FAKE_SRUN_NTASKS copies of CMD (plus FAKE_SRUN_EXTRA), signals forwarded.
const SRUN: &str = r#"#!/usr/bin/env bash
while [[ "${1:-}" == --* ]]; do shift; done
pids=()
for _ in $(seq 1 "${FAKE_SRUN_NTASKS:-2}"); do
    # shellcheck disable=SC2086
    "$@" $FAKE_SRUN_EXTRA &
    pids+=($!)
done
trap 'kill -TERM "${pids[@]}" 2>/dev/null' TERM INT
trap 'kill -USR1 "${pids[@]}" 2>/dev/null' USR1
status=0
for p in "${pids[@]}"; do
    while kill -0 "$p" 2>/dev/null; do wait "$p" || true; done
    wait "$p" || status=$?
done
exit "$status"
"#;

/// `scontrol show hostnames LIST` → localhost; `scontrol requeue ID` → recorded.
const SCONTROL: &str = r#"#!/usr/bin/env bash
case "$1 ${2:-}" in
    "show hostnames") echo localhost ;;
    requeue*) echo "$2" >>"$FAKE_SLURM_DIR/requeued" ;;
    *) echo "fake scontrol: $*" >&2; exit 1 ;;
esac
"#;

fn write_exe(path: &Path, text: &str) {
    use std::os::unix::fs::PermissionsExt;
    std::fs::write(path, text).unwrap();
    std::fs::set_permissions(path, std::fs::Permissions::from_mode(0o755)).unwrap();
}

fn run_pilot(dir: &Path, script: &Path, log: &str) -> Child {
    let path = format!(
        "{}:{}",
        dir.join("bin").display(),
        std::env::var("PATH").unwrap_or_default()
    );
    Command::new("bash")
        .arg(script)
        .current_dir(dir)
        .env("PATH", path)
        .env("SLURM_JOB_ID", "4242")
        .env("SLURM_JOB_NODELIST", "localhost")
        .env("SLURM_JOB_NUM_NODES", "1")
        .env("SLURM_SUBMIT_DIR", dir)
        .env("SWEEP_PILOT_LISTEN", "127.0.0.1")
        .env("FAKE_SLURM_DIR", dir)
        .env("FAKE_SRUN_NTASKS", "2")
        .env("FAKE_SRUN_EXTRA", "--hold-ms 700")
        .stdout(std::fs::File::create(dir.join(format!("{log}.out"))).unwrap())
        .stderr(std::fs::File::create(dir.join(format!("{log}.err"))).unwrap())
        .spawn()
        .expect("bash")
}

fn wait_timeout(c: &mut Child, t: Duration) -> Option<std::process::ExitStatus> {
    let start = Instant::now();
    while start.elapsed() < t {
        if let Some(s) = c.try_wait().unwrap() {
            return Some(s);
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    let _ = c.kill();
    None
}

fn rows(out: &Path) -> u64 {
    sweep_store::list_parts(out)
        .unwrap()
        .iter()
        .map(|f| sweep_store::read_file_meta(f).unwrap().rows)
        .sum()
}

fn logs(dir: &Path, log: &str) -> String {
    let r =
        |ext: &str| std::fs::read_to_string(dir.join(format!("{log}.{ext}"))).unwrap_or_default();
    format!("--- stdout\n{}\n--- stderr\n{}", r("out"), r("err"))
}

#[test]
fn the_pilot_drains_on_sigusr1_requeues_and_the_next_allocation_finishes() {
    let t0 = Instant::now();
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    std::fs::create_dir(dir.join("bin")).unwrap();
    write_exe(&dir.join("bin/srun"), SRUN);
    write_exe(&dir.join("bin/scontrol"), SCONTROL);
    let grid = dir.join("grid.yaml");
    std::fs::write(&grid, GRID).unwrap();
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let profile = dir.join("local.profile.yaml");
    std::fs::write(
        &profile,
        format!("nodes: 1\nntasks_per_node: 2\ntime: \"00:10:00\"\nsignal_seconds: 60\nport: {port}\nbinary: {SWEEP}\n"),
    )
    .unwrap();
    let out = dir.join("results");
    let rendered = Command::new(SWEEP)
        .arg("submit")
        .arg(&grid)
        .arg("--slurm")
        .arg(&profile)
        .arg("--dry-run")
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(
        rendered.status.success(),
        "{}",
        String::from_utf8_lossy(&rendered.stderr)
    );
    let script = dir.join("pilot.sbatch");
    std::fs::write(&script, &rendered.stdout).unwrap();
    let total = 120_000u64;

    // Allocation 1: interrupted by the walltime signal once some results are published.
    let mut first = run_pilot(dir, &script, "alloc1");
    let start = Instant::now();
    while rows(&out) == 0 {
        assert!(
            start.elapsed() < Duration::from_secs(30),
            "no results\n{}",
            logs(dir, "alloc1")
        );
        assert!(
            first.try_wait().unwrap().is_none(),
            "pilot ended early\n{}",
            logs(dir, "alloc1")
        );
        std::thread::sleep(Duration::from_millis(100));
    }
    // SAFETY: signalling our own child.
    assert_eq!(
        unsafe { libc::kill(first.id() as libc::pid_t, libc::SIGUSR1) },
        0
    );
    let st = wait_timeout(&mut first, Duration::from_secs(40))
        .unwrap_or_else(|| panic!("the pilot did not drain\n{}", logs(dir, "alloc1")));
    assert!(
        st.success(),
        "drained pilot exits 0 after requeueing: {st}\n{}",
        logs(dir, "alloc1")
    );
    let requeued = std::fs::read_to_string(dir.join("requeued")).unwrap_or_default();
    assert_eq!(
        requeued.trim(),
        "4242",
        "the pilot requeues its own job\n{}",
        logs(dir, "alloc1")
    );
    let after_first = rows(&out);
    assert!(
        after_first > 0 && after_first < total,
        "{after_first} rows after the drain"
    );

    // Allocation 2 (the requeued job): resumes and finishes.
    let mut second = run_pilot(dir, &script, "alloc2");
    let st = wait_timeout(&mut second, Duration::from_secs(40)).unwrap_or_else(|| {
        panic!(
            "the second allocation did not finish\n{}",
            logs(dir, "alloc2")
        )
    });
    assert!(
        st.success(),
        "second allocation: {st}\n{}",
        logs(dir, "alloc2")
    );
    let err2 = std::fs::read_to_string(dir.join("alloc2.err")).unwrap();
    assert!(
        err2.contains(&format!("{total} points, {after_first} already done")),
        "the second allocation resumes from the {after_first} rows on disk\n{err2}"
    );
    let requeued = std::fs::read_to_string(dir.join("requeued")).unwrap();
    assert_eq!(
        requeued.lines().count(),
        1,
        "a finished allocation does not requeue"
    );

    let g = sweep_grid::Grid::from_file(&grid).unwrap();
    let mut seen = vec![false; total as usize];
    for f in sweep_store::list_parts(&out).unwrap() {
        let k = sweep_store::read_keys(&f).unwrap();
        for r in 0..k.point_id.len() {
            let p = g
                .find(
                    k.model[r],
                    k.p_over_pstar[r],
                    k.b_tilde[r],
                    k.delta_l[r],
                    k.i[r],
                )
                .unwrap();
            assert!(!seen[p.index as usize], "point {} twice", p.index);
            seen[p.index as usize] = true;
        }
    }
    assert!(seen.iter().all(|&s| s), "every point has a result");
    assert!(
        t0.elapsed() < Duration::from_secs(60),
        "took {:?}",
        t0.elapsed()
    );
}
