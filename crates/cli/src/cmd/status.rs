//! `sweep status [--coordinator URL]`: each sweep's progress, leases and failures.

use crate::cmd::submit::runtime;
use anyhow::Context;
use std::path::PathBuf;
use std::process::ExitCode;
use sweep_rpc::auth::token_from;
use sweep_rpc::client::{connect, ConnectOptions};
use sweep_rpc::pb;

#[derive(clap::Args)]
pub struct StatusArgs {
    /// The coordinator.
    #[arg(long, default_value = "http://127.0.0.1:50051")]
    pub coordinator: String,
    /// Only this sweep id.
    #[arg(long)]
    pub sweep: Option<String>,
    /// File holding the shared token (default: env SWEEP_TOKEN).
    #[arg(long)]
    pub token_file: Option<PathBuf>,
    /// CA certificate (PEM) of an https:// coordinator.
    #[arg(long)]
    pub tls_ca: Option<PathBuf>,
    /// Print JSON instead of text.
    #[arg(long)]
    pub json: bool,
}

pub fn run(args: StatusArgs) -> anyhow::Result<ExitCode> {
    let opts = ConnectOptions {
        url: args.coordinator.clone(),
        token: token_from(args.token_file.as_deref())?,
        tls_ca: args.tls_ca.clone(),
    };
    let rt = runtime()?;
    let st = rt.block_on(async {
        let mut c = connect(&opts)
            .await
            .with_context(|| format!("connecting to the coordinator at {}", opts.url))?;
        let r = c
            .status(pb::StatusRequest {
                sweep_id: args.sweep.clone().unwrap_or_default(),
            })
            .await
            .map_err(sweep_rpc::RpcError::from)?;
        anyhow::Ok(r.into_inner())
    })?;
    if args.json {
        let sweeps: Vec<_> = st
            .sweeps
            .iter()
            .map(|s| {
                serde_json::json!({
                    "sweep_id": s.sweep_id, "name": s.name, "out_dir": s.out_dir,
                    "total": s.total, "done": s.done, "flushed": s.flushed,
                    "in_flight": s.in_flight, "leases": s.leases, "failed": s.failed,
                    "exhausted": s.exhausted, "not_steady": s.not_steady,
                    "lost_leases": s.lost_leases, "finished": s.finished, "rate": s.rate,
                    "failures": s.failures.iter().map(|f| serde_json::json!({
                        "point_id": f.point_id, "index": f.index, "reason": f.reason,
                        "attempts": f.attempts, "recorded": f.recorded})).collect::<Vec<_>>(),
                })
            })
            .collect();
        let workers: Vec<_> = st
            .workers
            .iter()
            .map(|w| {
                serde_json::json!({"worker_id": w.worker_id, "hostname": w.hostname, "slots": w.slots,
                    "leases": w.leases, "completed": w.completed, "last_seen_ms_ago": w.last_seen_ms_ago})
            })
            .collect();
        println!(
            "{}",
            serde_json::json!({"sweeps": sweeps, "workers": workers})
        );
        return Ok(ExitCode::SUCCESS);
    }
    if st.sweeps.is_empty() {
        println!("no sweeps on {}", args.coordinator);
    }
    for s in &st.sweeps {
        let pct = 100.0 * s.done as f64 / s.total.max(1) as f64;
        println!(
            "{} ({}): {}/{} done ({pct:.1}%), {} written, {} in flight in {} leases, {} failed, {:.0} points/s{} -> {}",
            s.name,
            s.sweep_id,
            s.done,
            s.total,
            s.flushed,
            s.in_flight,
            s.leases,
            s.failed,
            s.rate,
            if s.finished { ", finished" } else { "" },
            s.out_dir
        );
        if s.lost_leases > 0 {
            println!("  {} leases lost and re-queued", s.lost_leases);
        }
        for f in s.failures.iter().take(20) {
            println!(
                "  failed {} (index {}, {} attempts): {}",
                f.point_id, f.index, f.attempts, f.reason
            );
        }
    }
    for w in &st.workers {
        println!(
            "worker {} on {}: {} slots, {} leases, {} points, seen {} ms ago",
            w.worker_id, w.hostname, w.slots, w.leases, w.completed, w.last_seen_ms_ago
        );
    }
    Ok(ExitCode::SUCCESS)
}
