//! `sweep submit GRID.yaml`: run every point of a grid.
//!
//! Without `--coordinator`: the embedded default, a coordinator on 127.0.0.1 (port chosen by
//! the OS) in this process plus `--workers` local workers that talk to it over loopback gRPC,
//! exactly as remote workers would. With `--coordinator URL`: the grid is sent to a running
//! coordinator and this command follows its progress (re-submitting if the coordinator
//! restarts). Exit status 0 only when every point has a result and none failed.

use anyhow::Context;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::{Duration, Instant};
use sweep_grid::{Grid, DEFAULT_MAX_POINTS};
use sweep_rpc::client::ConnectOptions;
use sweep_rpc::coordinator::{serve, Coordinator, CoordinatorConfig};
use sweep_rpc::pb;
use sweep_rpc::worker::{run_worker, WorkerConfig};

#[derive(clap::Args)]
pub struct SubmitArgs {
    /// The grid file (see docs/grid.md).
    pub grid: PathBuf,
    /// Results directory (overrides the grid's `output`).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Local workers of the embedded coordinator (default: one per core).
    #[arg(long)]
    pub workers: Option<usize>,
    /// Refuse grids with more points than this.
    #[arg(long, default_value_t = DEFAULT_MAX_POINTS)]
    pub max_points: u64,
    /// Send the sweep to this running coordinator (`http://host:port`) instead.
    #[arg(long)]
    pub coordinator: Option<String>,
    /// With --coordinator: return once the sweep is accepted instead of following it.
    #[arg(long)]
    pub detach: bool,
    /// Shared token file for --coordinator (default: env SWEEP_TOKEN).
    #[arg(long)]
    pub token_file: Option<PathBuf>,
    /// CA certificate (PEM) of an https:// coordinator.
    #[arg(long)]
    pub tls_ca: Option<PathBuf>,
    /// Attempts per point that count against its retry budget.
    #[arg(long, default_value_t = 3)]
    pub max_attempts: u32,
    /// Lease time-to-live of the embedded coordinator in ms (env SWEEP_LEASE_TTL_MS).
    #[arg(long)]
    pub lease_ttl_ms: Option<u64>,
    /// Do not draw a progress bar.
    #[arg(long)]
    pub no_progress: bool,
    /// Print the process's peak resident memory (VmHWM) at the end.
    #[arg(long)]
    pub report_memory: bool,
    /// Render a SLURM pilot allocation for this grid with this cluster profile and sbatch it.
    #[arg(long)]
    pub slurm: Option<String>,
    /// With --slurm: print the sbatch file instead of submitting it.
    #[arg(long)]
    pub dry_run: bool,
}

pub fn run(args: SubmitArgs) -> anyhow::Result<ExitCode> {
    if let Some(profile) = &args.slurm {
        return crate::cmd::slurm::submit(&args.grid, profile, args.dry_run, args.out.as_deref());
    }
    if args.dry_run {
        anyhow::bail!("--dry-run is only meaningful with --slurm PROFILE");
    }
    init_tracing();
    // Validate locally first: bad input is refused before anything runs, with file:line:col.
    let grid = Grid::from_file(&args.grid)?;
    grid.check_limit(args.max_points)?;
    let out = match (&args.out, &grid.output) {
        (Some(o), _) => o.clone(),
        (None, Some(o)) => o.clone(),
        (None, None) => anyhow::bail!(
            "{}: the grid has no `output:` and no --out was given",
            args.grid.display()
        ),
    };
    let grid_yaml = grid.text.clone();
    let base_dir = std::path::absolute(
        args.grid
            .parent()
            .filter(|p| !p.as_os_str().is_empty())
            .unwrap_or(std::path::Path::new(".")),
    )
    .context("resolving the grid's directory")?;
    let req = pb::SubmitSweepRequest {
        grid_yaml,
        grid_file: args.grid.display().to_string(),
        base_dir: base_dir.display().to_string(),
        out_dir: std::path::absolute(&out)
            .unwrap_or(out.clone())
            .display()
            .to_string(),
        max_points: args.max_points,
        max_attempts: args.max_attempts,
    };
    let rt = runtime()?;
    match &args.coordinator {
        Some(url) => {
            let token = sweep_rpc::auth::token_from(args.token_file.as_deref())?;
            let opts = ConnectOptions {
                url: url.clone(),
                token,
                tls_ca: args.tls_ca.clone(),
            };
            rt.block_on(remote(opts, req, &args))
        }
        None => rt.block_on(embedded(req, &args)),
    }
}

async fn embedded(req: pb::SubmitSweepRequest, args: &SubmitArgs) -> anyhow::Result<ExitCode> {
    let mut cfg = CoordinatorConfig::default().with_env_overrides();
    if let Some(ms) = args.lease_ttl_ms {
        cfg.lease_ttl = Duration::from_millis(ms.max(1));
    }
    let coord = Coordinator::new(cfg);
    let t0 = Instant::now();
    let sub = coord.submit(req).await?;
    for w in &sub.warnings {
        eprintln!("warning: {w}");
    }
    let running = serve(coord.clone(), "127.0.0.1:0".parse()?).await?;
    let url = running.url();
    let n = args
        .workers
        .unwrap_or_else(|| {
            std::thread::available_parallelism()
                .map(|n| n.get())
                .unwrap_or(1)
        })
        .max(1);
    let (stop_tx, stop_rx) = tokio::sync::watch::channel(false);
    let mut workers = Vec::with_capacity(n);
    if sub.already_done < sub.total {
        for _ in 0..n {
            let wc = WorkerConfig::new(url.clone());
            workers.push(tokio::spawn(run_worker(wc, stop_rx.clone())));
        }
    }
    let mut bar = Progress::new(sub.total, sub.already_done, args.no_progress);
    let interrupted = loop {
        let st = coord.status(&sub.sweep_id);
        let Some(s) = st.sweeps.first() else {
            anyhow::bail!("internal: the sweep vanished from the coordinator");
        };
        bar.update(s);
        if s.finished {
            break false;
        }
        if workers.iter().all(|w| w.is_finished()) && !workers.is_empty() {
            // Every worker ended before the sweep did: report rather than wait forever.
            let mut msgs = Vec::new();
            for w in workers.drain(..) {
                if let Ok(Err(e)) = w.await {
                    msgs.push(e.to_string());
                }
            }
            running.shutdown().await;
            anyhow::bail!(
                "all local workers stopped before the sweep finished: {}",
                msgs.join("; ")
            );
        }
        tokio::select! {
            _ = tokio::time::sleep(Duration::from_millis(100)) => {}
            _ = interrupted() => break true,
        }
    };
    let _ = stop_tx.send(true);
    for w in workers {
        let _ = tokio::time::timeout(Duration::from_secs(5), w).await;
    }
    running.shutdown().await;
    let st = coord.status(&sub.sweep_id);
    let s = st.sweeps.first().cloned().unwrap_or_default();
    bar.finish(&s);
    let code = summary(&s, t0.elapsed(), interrupted);
    if args.report_memory {
        report_memory();
    }
    Ok(code)
}

async fn remote(
    opts: ConnectOptions,
    req: pb::SubmitSweepRequest,
    args: &SubmitArgs,
) -> anyhow::Result<ExitCode> {
    let t0 = Instant::now();
    let mut client = sweep_rpc::client::connect(&opts)
        .await
        .with_context(|| format!("connecting to the coordinator at {}", opts.url))?;
    let sub = client
        .submit_sweep(req.clone())
        .await
        .map_err(sweep_rpc::RpcError::from)?
        .into_inner();
    for w in &sub.warnings {
        eprintln!("warning: {w}");
    }
    eprintln!(
        "sweep {} ({}) submitted: {} points, {} already done, results in {}",
        sub.name, sub.sweep_id, sub.total, sub.already_done, sub.out_dir
    );
    if args.detach {
        println!("{}", sub.sweep_id);
        return Ok(ExitCode::SUCCESS);
    }
    let mut bar = Progress::new(sub.total, sub.already_done, args.no_progress);
    let mut sweep_id = sub.sweep_id.clone();
    let mut last = pb::SweepStatus::default();
    let interrupted = loop {
        let got = client
            .status(pb::StatusRequest {
                sweep_id: sweep_id.clone(),
            })
            .await;
        match got {
            Ok(r) => match r.into_inner().sweeps.into_iter().next() {
                Some(s) => {
                    bar.update(&s);
                    let fin = s.finished;
                    last = s;
                    if fin {
                        break false;
                    }
                }
                None => {
                    // A restarted coordinator does not know the sweep: submit it again (the
                    // results on disk are reconciled, so nothing done is recomputed).
                    let sub = client
                        .submit_sweep(req.clone())
                        .await
                        .map_err(sweep_rpc::RpcError::from)?
                        .into_inner();
                    sweep_id = sub.sweep_id;
                }
            },
            Err(e) => {
                tracing::warn!("coordinator unreachable ({e}); retrying");
                tokio::time::sleep(Duration::from_millis(500)).await;
                if let Ok(c) = sweep_rpc::client::connect(&opts).await {
                    client = c;
                }
            }
        }
        tokio::select! {
            _ = tokio::time::sleep(Duration::from_millis(200)) => {}
            _ = interrupted() => break true,
        }
    };
    bar.finish(&last);
    Ok(summary(&last, t0.elapsed(), interrupted))
}

// ---- helpers shared by the orchestration commands (coordinator, worker, status, explain) ----

/// Logs to stderr; `RUST_LOG` selects (default: warnings).
pub(crate) fn init_tracing() {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("warn"));
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .try_init();
}

/// The async runtime of a command.
pub(crate) fn runtime() -> anyhow::Result<tokio::runtime::Runtime> {
    tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
        .context("starting the async runtime")
}

/// Resolves on Ctrl-C or SIGTERM.
pub(crate) async fn interrupted() {
    let term = async {
        match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            Ok(mut s) => {
                s.recv().await;
            }
            Err(_) => std::future::pending::<()>().await,
        }
    };
    tokio::select! {
        _ = tokio::signal::ctrl_c() => {}
        _ = term => {}
    }
}

/// Done/total, rate and ETA on stderr (hidden when stderr is not a terminal).
pub(crate) struct Progress {
    bar: Option<indicatif::ProgressBar>,
}

impl Progress {
    pub(crate) fn new(total: u64, already: u64, hidden: bool) -> Progress {
        if hidden {
            return Progress { bar: None };
        }
        let bar = indicatif::ProgressBar::new(total);
        bar.set_style(
            indicatif::ProgressStyle::with_template(
                "{bar:40.cyan/blue} {pos}/{len} points  {msg}  ETA {eta}",
            )
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
        bar.set_position(already);
        Progress { bar: Some(bar) }
    }

    pub(crate) fn update(&mut self, s: &pb::SweepStatus) {
        if let Some(b) = &self.bar {
            b.set_position(s.done);
            let failed = if s.failed > 0 {
                format!(", {} failed", s.failed)
            } else {
                String::new()
            };
            b.set_message(format!("{:.0} points/s{failed}", s.rate));
        }
    }

    pub(crate) fn finish(&mut self, s: &pb::SweepStatus) {
        if let Some(b) = self.bar.take() {
            b.set_position(s.done);
            b.finish_and_clear();
        }
    }
}

/// Prints the end-of-run summary; exit 0 only when every point has a result and none failed.
pub(crate) fn summary(s: &pb::SweepStatus, elapsed: Duration, interrupted: bool) -> ExitCode {
    let computed = s.done.saturating_sub(s.already_done);
    let secs = elapsed.as_secs_f64();
    eprintln!(
        "sweep {}: {}/{} points have results ({} computed now, {} already on disk) in {:.2} s ({:.0} points/s); {} failed; results in {}",
        s.name,
        s.done,
        s.total,
        computed,
        s.already_done,
        secs,
        computed as f64 / secs.max(1e-9),
        s.failed,
        s.out_dir
    );
    if s.not_steady > 0 {
        eprintln!(
            "  {} DEM points did not reach a steady state (status not_steady)",
            s.not_steady
        );
    }
    if s.lost_leases > 0 {
        eprintln!(
            "  {} leases were lost (worker gone) and their points re-leased",
            s.lost_leases
        );
    }
    if !s.write_error.is_empty() {
        eprintln!("  last write error: {}", s.write_error);
    }
    for f in s.failures.iter().take(10) {
        let kind = if f.recorded {
            "row status failed"
        } else {
            "no result: attempts exhausted"
        };
        eprintln!(
            "  failed {} (index {}, {} attempts, {kind}): {}",
            f.point_id, f.index, f.attempts, f.reason
        );
    }
    if s.failures.len() > 10 {
        eprintln!("  ... and {} more", s.failed.saturating_sub(10));
    }
    if interrupted {
        eprintln!("interrupted: run the same command again to compute only the missing points");
        return ExitCode::from(130);
    }
    if s.done == s.total && s.failed == 0 && s.finished {
        ExitCode::SUCCESS
    } else {
        if s.done < s.total {
            eprintln!(
                "{} points have no result; run the same command again to retry them",
                s.total - s.done
            );
        }
        ExitCode::FAILURE
    }
}

/// Peak resident memory of this process (VmHWM from /proc/self/status).
pub(crate) fn peak_rss_kib() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    s.lines()
        .find(|l| l.starts_with("VmHWM:"))
        .and_then(|l| l.split_whitespace().nth(1))
        .and_then(|v| v.parse().ok())
}

pub(crate) fn report_memory() {
    match peak_rss_kib() {
        Some(k) => eprintln!("peak RSS (VmHWM): {:.1} MiB", k as f64 / 1024.0),
        None => eprintln!("peak RSS: unavailable (no /proc/self/status)"),
    }
}
