//! `sweep worker --coordinator URL`: lease points from a coordinator and compute them.

use crate::cmd::submit::{init_tracing, interrupted, runtime};
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;
use sweep_rpc::auth::token_from;
use sweep_rpc::worker::{run_worker, WorkerConfig};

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
    let rt = runtime()?;
    rt.block_on(async move {
        let (stop_tx, stop_rx) = tokio::sync::watch::channel(false);
        let w = tokio::spawn(run_worker(cfg, stop_rx));
        tokio::select! {
            r = w => {
                let stats = r??;
                eprintln!("worker: coordinator finished; {} points in {} leases", stats.points, stats.leases);
                Ok(ExitCode::SUCCESS)
            }
            _ = interrupted() => {
                // Hand the points in hand back (worker leaving: no retry cost), then exit.
                let _ = stop_tx.send(true);
                tokio::time::sleep(Duration::from_millis(300)).await;
                eprintln!("worker: stopped");
                Ok(ExitCode::from(130))
            }
        }
    })
}
