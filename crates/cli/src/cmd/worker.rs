//! `sweep worker --coordinator URL`: lease points from a coordinator and compute them.
//!
//! Signals: SIGINT/SIGTERM hand the points in hand back and exit 130. SIGUSR1 (what SLURM's
//! `--signal=B:USR1@T` delivers before the walltime, forwarded by `srun`) drains: no new lease,
//! the lease in hand is evaluated and completed, exit 0; after `--drain-timeout-s` whatever is
//! still in hand is handed back (not counted against the points' retry budget) and the worker
//! exits 0 as well, so the next allocation computes those points.

use crate::cmd::submit::{init_tracing, interrupted, runtime};
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;
use sweep_rpc::auth::token_from;
use sweep_rpc::worker::{run_worker_draining, WorkerConfig};

#[derive(clap::Args)]
pub struct WorkerArgs {
    /// The coordinator, `http://host:port` (or `https://`).
    #[arg(long, default_value = "http://127.0.0.1:50051")]
    pub coordinator: String,
    /// Points computed in parallel (default: one per core).
    #[arg(long)]
    pub slots: Option<u32>,
    /// File holding the shared token (default: env SWEEP_TOKEN).
    #[arg(long)]
    pub token_file: Option<PathBuf>,
    /// CA certificate (PEM) of an https:// coordinator.
    #[arg(long)]
    pub tls_ca: Option<PathBuf>,
    /// Keep trying to reach the coordinator this many seconds at start.
    #[arg(long, default_value_t = 60)]
    pub patience_s: u64,
    /// Largest lease per slot in points (leases are sized to ~0.2 s of work within this).
    #[arg(long, default_value_t = 8192)]
    pub max_points_per_slot: u32,
    /// Fault injection (tests, demonstrations): hold each lease this many ms before
    /// completing it, heartbeating meanwhile.
    #[arg(long, default_value_t = 0, hide = true)]
    pub hold_ms: u64,
    /// After SIGUSR1 (drain), seconds to finish the lease in hand before handing it back.
    #[arg(long, default_value_t = 60)]
    pub drain_timeout_s: u64,
}

pub fn run(args: WorkerArgs) -> anyhow::Result<ExitCode> {
    init_tracing();
    let mut cfg = WorkerConfig::new(args.coordinator.clone());
    cfg.connect.token = token_from(args.token_file.as_deref())?;
    cfg.connect.tls_ca = args.tls_ca.clone();
    cfg.slots = args
        .slots
        .unwrap_or_else(|| {
            std::thread::available_parallelism()
                .map(|n| n.get() as u32)
                .unwrap_or(1)
        })
        .max(1);
    cfg.connect_patience = Duration::from_secs(args.patience_s);
    cfg.hold = Duration::from_millis(args.hold_ms);
    cfg.max_points_per_slot = args.max_points_per_slot.max(1);
    let drain_timeout = Duration::from_secs(args.drain_timeout_s);
    let rt = runtime()?;
    rt.block_on(async move {
        let (stop_tx, stop_rx) = tokio::sync::watch::channel(false);
        let (drain_tx, drain_rx) = tokio::sync::watch::channel(false);
        let mut usr1 =
            tokio::signal::unix::signal(tokio::signal::unix::SignalKind::user_defined1())?;
        let mut w = tokio::spawn(run_worker_draining(cfg, stop_rx, drain_rx));
        let intr = interrupted();
        tokio::pin!(intr);
        let mut deadline: Option<tokio::time::Instant> = None;
        loop {
            let timeout = async {
                match deadline {
                    Some(d) => tokio::time::sleep_until(d).await,
                    None => std::future::pending::<()>().await,
                }
            };
            tokio::select! {
                r = &mut w => {
                    let stats = r??;
                    let why = if deadline.is_some() { "drained" } else { "coordinator finished" };
                    eprintln!("worker: {why}; {} points in {} leases", stats.points, stats.leases);
                    return Ok(ExitCode::SUCCESS);
                }
                _ = usr1.recv(), if deadline.is_none() => {
                    eprintln!(
                        "worker: draining (SIGUSR1): no new lease; finishing the one in hand (up to {}s)",
                        drain_timeout.as_secs()
                    );
                    let _ = drain_tx.send(true);
                    deadline = Some(tokio::time::Instant::now() + drain_timeout);
                }
                _ = timeout => {
                    // The drain budget is spent: hand back what is still in hand (not counted
                    // against the points' budget) and leave.
                    let _ = stop_tx.send(true);
                    let _ = tokio::time::timeout(Duration::from_secs(5), &mut w).await;
                    eprintln!("worker: drain timeout after {}s; the rest was handed back", drain_timeout.as_secs());
                    return Ok(ExitCode::SUCCESS);
                }
                _ = &mut intr => {
                    // Hand the points in hand back (worker leaving: no retry cost), then exit.
                    let _ = stop_tx.send(true);
                    let _ = tokio::time::timeout(Duration::from_secs(5), &mut w).await;
                    eprintln!("worker: stopped");
                    return Ok(ExitCode::from(130));
                }
            }
        }
    })
}
