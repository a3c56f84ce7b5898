//! `sweep coordinator --listen ADDR`: a coordinator that workers connect to.

use crate::cmd::submit::{init_tracing, interrupted, report_memory, runtime};
use std::net::SocketAddr;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;
use sweep_rpc::auth::{token_from, ServerTls};
use sweep_rpc::coordinator::{serve, Coordinator, CoordinatorConfig};

#[derive(clap::Args)]
pub struct CoordinatorArgs {
    /// Address to listen on. Anything but loopback requires a token.
    #[arg(long, default_value = "127.0.0.1:50051")]
    pub listen: SocketAddr,
    /// File holding the shared token (default: env SWEEP_TOKEN).
    #[arg(long)]
    pub token_file: Option<PathBuf>,
    /// TLS certificate chain (PEM); with --tls-key enables TLS.
    #[arg(long, requires = "tls_key")]
    pub tls_cert: Option<PathBuf>,
    /// TLS private key (PEM).
    #[arg(long, requires = "tls_cert")]
    pub tls_key: Option<PathBuf>,
    /// Lease time-to-live in ms (env SWEEP_LEASE_TTL_MS; default 30000).
    #[arg(long)]
    pub lease_ttl_ms: Option<u64>,
    /// Write a part file every this many results (default 100000).
    #[arg(long)]
    pub flush_rows: Option<usize>,
    /// ... or when the oldest buffered result is this old, in ms (default 2000).
    #[arg(long)]
    pub flush_ms: Option<u64>,
    /// Submit this grid at start (repeatable), as `sweep submit --coordinator` would.
    #[arg(long)]
    pub submit: Vec<PathBuf>,
    /// Output directory for --submit grids (default: each grid's `output`).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Exit once every sweep has finished (workers are told to stop).
    #[arg(long)]
    pub exit_when_done: bool,
}

pub fn run(args: CoordinatorArgs) -> anyhow::Result<ExitCode> {
    init_tracing();
    let token = token_from(args.token_file.as_deref())?;
    let mut cfg = CoordinatorConfig::default().with_env_overrides();
    cfg.token = token;
    if let Some(ms) = args.lease_ttl_ms {
        cfg.lease_ttl = Duration::from_millis(ms.max(1));
    }
    if let Some(n) = args.flush_rows {
        cfg.flush_rows = n.max(1);
    }
    if let Some(ms) = args.flush_ms {
        cfg.flush_interval = Duration::from_millis(ms);
    }
    if let (Some(cert), Some(key)) = (&args.tls_cert, &args.tls_key) {
        cfg.tls = Some(ServerTls {
            cert: cert.clone(),
            key: key.clone(),
        });
    }
    let rt = runtime()?;
    rt.block_on(async move {
        let coord = Coordinator::new(cfg);
        for g in &args.submit {
            let grid = sweep_grid::Grid::from_file(g)?;
            let base = std::path::absolute(g.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(std::path::Path::new(".")))?;
            let out = args.out.clone().map(|o| std::path::absolute(&o).unwrap_or(o));
            let r = coord
                .submit(sweep_rpc::pb::SubmitSweepRequest {
                    grid_yaml: grid.text.clone(),
                    grid_file: g.display().to_string(),
                    base_dir: base.display().to_string(),
                    out_dir: out.map(|o| o.display().to_string()).unwrap_or_default(),
                    max_points: 0,
                    max_attempts: 0,
                })
                .await?;
            for w in &r.warnings {
                eprintln!("warning: {w}");
            }
            eprintln!(
                "sweep {} ({}): {} points, {} already done",
                r.name, r.sweep_id, r.total, r.already_done
            );
        }
        let running = serve(coord.clone(), args.listen).await?;
        // One line on stdout with the address, for scripts (and tests using port 0).
        println!("coordinator listening on {}", running.url());
        use std::io::Write as _;
        let _ = std::io::stdout().flush();
        let all_done = async {
            loop {
                tokio::time::sleep(Duration::from_millis(200)).await;
                let st = coord.status("");
                if args.exit_when_done && !st.sweeps.is_empty() && st.sweeps.iter().all(|s| s.finished) {
                    break;
                }
            }
        };
        tokio::select! {
            _ = interrupted() => eprintln!("coordinator: stopping (buffered results are written first)"),
            _ = all_done => eprintln!("coordinator: every sweep finished"),
        }
        // Tell workers to stop, then give them a moment to hear it before the socket closes.
        coord.begin_shutdown();
        tokio::time::sleep(Duration::from_millis(300)).await;
        running.shutdown().await;
        let st = coord.status("");
        let mut code = ExitCode::SUCCESS;
        for s in &st.sweeps {
            eprintln!(
                "sweep {} ({}): {}/{} done ({} already on disk at start), {} failed, {} leases lost and re-queued, results in {}",
                s.name, s.sweep_id, s.done, s.total, s.already_done, s.failed, s.lost_leases, s.out_dir
            );
            if !(s.finished && s.failed == 0) {
                code = ExitCode::FAILURE;
            }
        }
        report_memory();
        Ok(code)
    })
}
