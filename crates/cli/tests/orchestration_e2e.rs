//! End-to-end orchestration tests with the built `sweep` binary: embedded submit and resume,
//! a coordinator with two worker processes, a worker killed with SIGKILL mid-lease, a
//! coordinator killed and restarted, token authentication, `explain`.
//!
//! Every test checks exact counts: rows in the Parquet parts == distinct point ids == the grid
//! size, and the set of ids equals the grid's.

mod common;
use common::*;
use std::time::{Duration, Instant};
use sweep_grid::Grid;

#[test]
fn embedded_submit_resume_and_growth() {
    let dir = tempfile::tempdir().unwrap();
    let g = write_grid(dir.path(), "emb", 40);
    let out = dir.path().join("results");
    let o = run(
        &[
            "submit",
            g.to_str().unwrap(),
            "--workers",
            "2",
            "--no-progress",
        ],
        dir.path(),
        &[],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("480/480 points have results (480 computed now, 0 already on disk)"),
        "{}",
        stderr(&o)
    );
    assert_exactly_once(&g, &out);
    assert!(
        !dir.path()
            .join(".results.staging")
            .read_dir()
            .unwrap()
            .any(|_| true),
        "staging left empty"
    );

    // Same command again: nothing to compute.
    let o = run(
        &["submit", g.to_str().unwrap(), "--no-progress"],
        dir.path(),
        &[],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("480/480 points have results (0 computed now, 480 already on disk)"),
        "{}",
        stderr(&o)
    );

    // A grown grid (one more b_tilde value: 160 new points) computes only the new ones.
    let grown = grid_text("emb", 40).replace("[1.0, 3.5, 5.0]", "[1.0, 3.5, 5.0, 7.0]");
    std::fs::write(&g, grown).unwrap();
    let o = run(
        &["submit", g.to_str().unwrap(), "--no-progress"],
        dir.path(),
        &[],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("640/640 points have results (160 computed now, 480 already on disk)"),
        "{}",
        stderr(&o)
    );
    assert_exactly_once(&g, &out);

    // explain: the id of a stored row gives back its coordinates and verifies.
    let gr = Grid::from_file(&g).unwrap();
    let p = gr.point(123).unwrap();
    let id = gr.point_id(&p).to_hex();
    let o = run(
        &["explain", &id, "--out", out.to_str().unwrap()],
        dir.path(),
        &[],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["point_id"], id.as_str());
    assert_eq!(v["verified"], true);
    assert_eq!(v["model"], "meanfield");
    assert_eq!(v["I"].as_f64().unwrap(), p.i);
    assert_eq!(v["b_tilde"].as_f64().unwrap(), p.b_tilde);
    let o = run(
        &[
            "explain",
            "00000000000000000000000000000000",
            "--out",
            out.to_str().unwrap(),
        ],
        dir.path(),
        &[],
    );
    assert!(!o.status.success());
    assert!(stderr(&o).contains("has no row under"), "{}", stderr(&o));

    // A corrupt part file is reported, treated as missing, and does not stop the sweep.
    let parts = sweep_store::list_parts(&out).unwrap();
    let victim = &parts[0];
    let lost = sweep_store::read_keys(victim).unwrap().point_id.len();
    std::fs::write(victim, b"PAR1 truncated").unwrap();
    let o = run(
        &["submit", g.to_str().unwrap(), "--no-progress"],
        dir.path(),
        &[],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let e = stderr(&o);
    assert!(
        e.contains(&format!(
            "warning: {}: corrupt or unreadable results file",
            victim.display()
        )),
        "{e}"
    );
    assert!(
        e.contains(&format!(
            "({lost} computed now, {} already on disk)",
            640 - lost
        )),
        "{e}"
    );
    // Part names hash the ids in the order they were written: the recomputed part may have
    // replaced the corrupt file (same order) or sit beside it (other order).
    if sweep_store::read_keys(victim).is_err() {
        std::fs::remove_file(victim).unwrap();
    }
    assert_exactly_once(&g, &out);
}

#[test]
fn bad_grid_is_refused_before_anything_runs() {
    let dir = tempfile::tempdir().unwrap();
    let g = dir.path().join("bad.yaml");
    std::fs::write(
        &g,
        grid_text("bad", 40).replace("delta_L: [0.5, 0.9]", "delta_L: [0.5, -0.9]"),
    )
    .unwrap();
    let o = run(
        &["submit", g.to_str().unwrap(), "--no-progress"],
        dir.path(),
        &[],
    );
    assert!(!o.status.success());
    assert!(
        stderr(&o).contains("bad.yaml:6:18: `grid.delta_L` = -0.9: delta_L must be > 0"),
        "{}",
        stderr(&o)
    );
    assert!(!dir.path().join("results").exists(), "nothing ran");
    let o = run(
        &[
            "submit",
            g.to_str().unwrap().replace("bad", "emb").as_str(),
            "--no-progress",
        ],
        dir.path(),
        &[],
    );
    assert!(!o.status.success());
    let o = run(
        &["submit", g.to_str().unwrap(), "--max-points", "10"],
        dir.path(),
        &[],
    );
    assert!(!o.status.success());
}

#[test]
fn coordinator_and_two_workers_finish_with_every_point_once() {
    let dir = tempfile::tempdir().unwrap();
    let g = write_grid(dir.path(), "two", 50);
    let (mut c, url) = coordinator(
        dir.path(),
        &[
            "--listen",
            "127.0.0.1:0",
            "--submit",
            g.to_str().unwrap(),
            "--exit-when-done",
            "--flush-rows",
            "64",
        ],
        &[],
    );
    let _w1 = worker(dir.path(), &url, &[]);
    let _w2 = worker(dir.path(), &url, &[]);
    let (ok, _, err) = wait_exit(&mut c, Duration::from_secs(60));
    assert!(ok, "{err}");
    assert!(err.contains("600/600 done"), "{err}");
    assert_exactly_once(&g, &dir.path().join("results"));
    assert!(
        sweep_store::list_parts(&dir.path().join("results"))
            .unwrap()
            .len()
            >= 2,
        "flushed in batches"
    );
}

#[test]
fn worker_killed_mid_lease_has_its_points_released() {
    let dir = tempfile::tempdir().unwrap();
    let g = write_grid(dir.path(), "kill", 40);
    let (mut c, url) = coordinator(
        dir.path(),
        &[
            "--listen",
            "127.0.0.1:0",
            "--submit",
            g.to_str().unwrap(),
            "--exit-when-done",
            "--lease-ttl-ms",
            "600",
        ],
        &[],
    );
    // Worker A takes a lease and holds it (heartbeating) far longer than the test.
    let mut a = worker(dir.path(), &url, &["--hold-ms", "600000"]);
    let t0 = Instant::now();
    loop {
        let s = status_json(dir.path(), &url);
        if s["sweeps"][0]["in_flight"].as_u64().unwrap() > 0 {
            break;
        }
        assert!(
            t0.elapsed() < Duration::from_secs(20),
            "worker A never leased: {s}"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    // Heartbeats keep A's lease alive past its TTL...
    std::thread::sleep(Duration::from_millis(1500));
    let s = status_json(dir.path(), &url);
    assert!(s["sweeps"][0]["in_flight"].as_u64().unwrap() > 0, "{s}");
    assert_eq!(s["sweeps"][0]["lost_leases"], 0, "{s}");
    // ...until A is killed in the middle of it.
    // SAFETY: plain kill(2) of our own child's pid.
    unsafe {
        libc::kill(a.0.id() as i32, libc::SIGKILL);
    }
    let _ = a.0.wait();
    let _b = worker(dir.path(), &url, &[]);
    let (ok, _, err) = wait_exit(&mut c, Duration::from_secs(60));
    assert!(ok, "{err}");
    assert!(err.contains("480/480 done"), "{err}");
    assert!(
        err.contains(" 0 failed, 1 leases lost and re-queued"),
        "killing a worker is not a point failure: {err}"
    );
    assert_exactly_once(&g, &dir.path().join("results"));
}

#[test]
fn coordinator_killed_and_restarted_resumes_without_loss_or_duplicates() {
    let dir = tempfile::tempdir().unwrap();
    let g = write_grid(dir.path(), "crash", 200);
    let out = dir.path().join("results");
    let args = |listen: &str| {
        vec![
            "--listen".to_string(),
            listen.to_string(),
            "--submit".into(),
            g.to_str().unwrap().into(),
            "--exit-when-done".into(),
            "--flush-rows".into(),
            "32".into(),
            "--flush-ms".into(),
            "20".into(),
        ]
    };
    let a1 = args("127.0.0.1:0");
    let a1: Vec<&str> = a1.iter().map(|s| s.as_str()).collect();
    let (mut c1, url) = coordinator(dir.path(), &a1, &[]);
    // A slow worker: leases of 16 points, each held 20 ms, so the sweep takes a few seconds.
    let _w = worker(
        dir.path(),
        &url,
        &["--hold-ms", "20", "--max-points-per-slot", "16"],
    );
    let t0 = Instant::now();
    while sweep_store::list_parts(&out).unwrap().len() < 3 {
        assert!(t0.elapsed() < Duration::from_secs(30), "no progress");
        std::thread::sleep(Duration::from_millis(20));
    }
    // SAFETY: plain kill(2) of our own child's pid.
    unsafe {
        libc::kill(c1.0.id() as i32, libc::SIGKILL);
    }
    let _ = c1.0.wait();
    let before = stored_ids(&out).len();
    assert!(
        before > 0 && before < 2400,
        "killed mid-sweep ({before} rows)"
    );
    // Restart on the same address; the worker reconnects by itself.
    let addr = url.trim_start_matches("http://").to_string();
    let a2 = args(&addr);
    let a2: Vec<&str> = a2.iter().map(|s| s.as_str()).collect();
    let (mut c2, _) = coordinator(dir.path(), &a2, &[]);
    let (ok, _, err) = wait_exit(&mut c2, Duration::from_secs(90));
    assert!(ok, "{err}");
    assert!(err.contains("2400/2400 done"), "{err}");
    assert!(
        err.contains(&format!("({before} already on disk at start)")),
        "{err}"
    );
    assert_exactly_once(&g, &out);
}

#[test]
fn token_is_required_off_loopback_and_checked_on_every_call() {
    let dir = tempfile::tempdir().unwrap();
    // Off loopback without a token: refused.
    let o = run(&["coordinator", "--listen", "0.0.0.0:0"], dir.path(), &[]);
    assert!(!o.status.success());
    assert!(
        stderr(&o).contains("requires a shared token"),
        "{}",
        stderr(&o)
    );

    let tok = dir.path().join("token");
    std::fs::write(&tok, "s3cret-token\n").unwrap();
    let (_c, url) = coordinator(
        dir.path(),
        &[
            "--listen",
            "127.0.0.1:0",
            "--token-file",
            tok.to_str().unwrap(),
        ],
        &[],
    );
    let o = run(&["status", "--coordinator", &url], dir.path(), &[]);
    assert!(!o.status.success());
    assert!(
        stderr(&o).contains("Unauthenticated") || stderr(&o).contains("unauthenticated"),
        "{}",
        stderr(&o)
    );
    assert!(stderr(&o).contains("no token"), "{}", stderr(&o));
    let o = run(
        &["status", "--coordinator", &url],
        dir.path(),
        &[("SWEEP_TOKEN", "wrong")],
    );
    assert!(!o.status.success());
    assert!(stderr(&o).contains("wrong token"), "{}", stderr(&o));
    let o = run(
        &["status", "--coordinator", &url],
        dir.path(),
        &[("SWEEP_TOKEN", "s3cret-token")],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(String::from_utf8_lossy(&o.stdout).contains("no sweeps"));
    // With the token a sweep can be submitted remotely and computed by a worker.
    let g = write_grid(dir.path(), "tok", 10);
    let o = run(
        &[
            "submit",
            g.to_str().unwrap(),
            "--coordinator",
            &url,
            "--detach",
        ],
        dir.path(),
        &[("SWEEP_TOKEN", "s3cret-token")],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let o = run(
        &[
            "submit",
            g.to_str().unwrap(),
            "--coordinator",
            &url,
            "--detach",
        ],
        dir.path(),
        &[],
    );
    assert!(!o.status.success(), "submit without the token is refused");
}
