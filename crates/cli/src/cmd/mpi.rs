//! `mpirun -n N sweep mpi GRID.yaml [--out DIR]`: run a grid over MPI ranks (manager/worker).
//!
//! Rank 0 reconciles with the results on disk, hands out batches and writes the part files;
//! the other ranks evaluate (see `sweep-mpi` and `docs/mpi.md`). Needs the `mpi` feature:
//! `cargo build --release --features mpi`.

use std::path::PathBuf;
use std::process::ExitCode;

#[derive(clap::Args)]
pub struct MpiArgs {
    /// The grid file.
    pub grid: PathBuf,
    /// Output directory (overrides the grid's `output`).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Largest grid accepted, in points (default 10^7).
    #[arg(long)]
    pub max_points: Option<u64>,
    /// Largest batch of points sent to one rank at a time (DEM points always go alone).
    #[arg(long, default_value_t = 4096)]
    pub batch: usize,
    /// Publish a part file after this many results...
    #[arg(long, default_value_t = 200_000)]
    pub flush_rows: usize,
    /// ...or after this many seconds (bounds the work an abort loses).
    #[arg(long, default_value_t = 30.0)]
    pub flush_seconds: f64,
}

#[cfg(not(feature = "mpi"))]
pub fn run(args: MpiArgs) -> anyhow::Result<ExitCode> {
    let _ = args;
    anyhow::bail!("built without MPI: rebuild with --features mpi")
}

#[cfg(feature = "mpi")]
pub fn run(args: MpiArgs) -> anyhow::Result<ExitCode> {
    if args.batch == 0 || args.flush_rows == 0 {
        anyhow::bail!("--batch and --flush-rows must be at least 1");
    }
    if !(args.flush_seconds.is_finite() && args.flush_seconds > 0.0) {
        anyhow::bail!(
            "--flush-seconds must be a positive number of seconds, got {}",
            args.flush_seconds
        );
    }
    let config = sweep_mpi::Config {
        grid: args.grid.clone(),
        out: args.out,
        max_points: args.max_points,
        settings: sweep_mpi::Settings {
            max_batch: args.batch,
            flush_rows: args.flush_rows,
            flush_interval: std::time::Duration::from_secs_f64(args.flush_seconds),
            ..sweep_mpi::Settings::default()
        },
    };
    let report = match sweep_mpi::run(&config) {
        Ok(r) => r,
        // Workers stop quietly when rank 0 refused the job; rank 0 prints the reason.
        Err(sweep_mpi::Error::Refused(_)) => return Ok(ExitCode::FAILURE),
        // The library's errors name the file (and line) themselves.
        Err(e) => return Err(e.into()),
    };
    if report.rank != 0 {
        return Ok(ExitCode::SUCCESS);
    }
    let secs = report.elapsed.as_secs_f64();
    let out = report
        .out
        .as_ref()
        .map(|p| p.display().to_string())
        .unwrap_or_default();
    eprintln!(
        "sweep mpi: {} points, {} already done, {} computed on {} rank(s) in {:.2} s ({:.0} points/s) -> {}",
        report.total,
        report.already_done,
        report.computed,
        report.size,
        secs,
        report.computed as f64 / secs.max(1e-9),
        out
    );
    let missing = report.total - report.already_done - report.computed;
    if report.drained || missing > 0 {
        eprintln!("sweep mpi: stopped early (drain signal): {missing} points left; run the same command again to resume");
        // 75 = EX_TEMPFAIL: try again later (the pilot script requeues).
        return Ok(ExitCode::from(75));
    }
    Ok(ExitCode::SUCCESS)
}
