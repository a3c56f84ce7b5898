//! `sweep bench`: benchmarks that print figures (one JSON line each).

use std::process::ExitCode;
use std::time::Instant;

use anyhow::Context;
use sweep_dem::shear::{compact, shear, FrictionModel, ShearConfig};

/// Arguments of `sweep bench`.
#[derive(clap::Args)]
pub struct BenchArgs {
    /// What to benchmark.
    #[command(subcommand)]
    pub target: BenchTarget,
}

/// Benchmark targets.
#[derive(clap::Subcommand)]
pub enum BenchTarget {
    /// The DEM plane-shear cell: 20d x 20d x ~6d, ~2,800 flowing grains, d = 1 mm, P = 1000 Pa,
    /// I = 0.1, constant mu_p = 0.5, timed after compaction.
    Dem(DemBenchArgs),
}

/// Arguments of `sweep bench dem`.
#[derive(clap::Args)]
pub struct DemBenchArgs {
    /// Worker threads (subdomains).
    #[arg(long, default_value_t = 1)]
    pub threads: usize,
    /// Strain sheared in the timed part.
    #[arg(long, default_value_t = 0.5)]
    pub strain: f64,
    /// Packing seed.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
}

/// The time step of the peer's input (s), `scripts/lammps/in.shear_bench`.
const PEER_TIME_STEP_S: f64 = 2e-6;

pub fn run(args: BenchArgs) -> anyhow::Result<ExitCode> {
    match args.target {
        BenchTarget::Dem(a) => run_dem(a),
    }
}

fn run_dem(a: DemBenchArgs) -> anyhow::Result<ExitCode> {
    if !(a.strain.is_finite() && a.strain > 0.0) {
        anyhow::bail!("--strain must be a positive number, got {}", a.strain);
    }
    let cfg = ShearConfig {
        pressure_pa: 1000.0,
        diameter_m: 1e-3,
        cell_x_d: 20.0,
        cell_y_d: 20.0,
        height_d: 6.0,
        inertial_number: 0.1,
        friction: FrictionModel::Constant(0.5),
        min_strain: 0.0,
        window_strain: a.strain,
        strain_budget: a.strain,
        // Timed at full speed from the start, as the LAMMPS input does.
        ramp_strain: 0.0,
        seed: a.seed,
        threads: a.threads,
        ..ShearConfig::default()
    }
    // The LAMMPS input's time step: the same number of steps per unit strain in both codes.
    .with_time_step(PEER_TIME_STEP_S);
    let t0 = Instant::now();
    let packing = compact(&cfg).context("compacting the benchmark cell")?;
    let t_compact = t0.elapsed().as_secs_f64();
    let c1 = cpu_seconds();
    let t1 = Instant::now();
    let m = shear(&cfg, &packing).context("shearing the benchmark cell")?;
    let t = t1.elapsed().as_secs_f64();
    let cpu = cpu_seconds() - c1;
    let line = serde_json::json!({
        "bench": "dem",
        "threads": a.threads,
        "strain": m.strain,
        "seconds": t,
        "seconds_per_strain": t / m.strain,
        "flowing_particle_steps_per_s": m.flowing_particle_steps as f64 / t,
        "n_flowing": m.n_flowing,
        "n_particles": m.n_particles,
        "dt_s": m.dt,
        "steps": m.steps,
        "cpu_seconds": cpu,
        "cpu_seconds_per_strain": cpu / m.strain,
        "compaction_s": t_compact,
        "compaction_steps": packing.steps,
        "mu": m.mu,
        "phi": m.phi,
        "i_measured": m.i_measured,
    });
    println!("{line}");
    Ok(ExitCode::SUCCESS)
}

/// User + system CPU time of this process (s): on a shared machine the wall time depends on
/// the load, the CPU time much less.
pub(crate) fn cpu_seconds() -> f64 {
    // SAFETY: getrusage only writes the struct it is given.
    let mut ru: libc::rusage = unsafe { std::mem::zeroed() };
    let rc = unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut ru) };
    if rc != 0 {
        return f64::NAN;
    }
    let tv = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 * 1e-6;
    tv(ru.ru_utime) + tv(ru.ru_stime)
}
