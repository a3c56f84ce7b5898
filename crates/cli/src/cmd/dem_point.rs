//! `sweep dem-point`: one DEM plane-shear point from flags, printed as JSON.

use std::process::ExitCode;

use anyhow::{bail, Context};
use std::sync::Arc;
use std::time::Instant;

use sweep_dem::exchange::Exchange;
use sweep_dem::shear::{compact_on, shear_on, Cohesion, FrictionModel, ShearConfig};

/// Arguments of `sweep dem-point`.
#[derive(clap::Args)]
pub struct DemPointArgs {
    /// Imposed pressure P (Pa).
    #[arg(long, default_value_t = 1000.0)]
    pub pressure_pa: f64,
    /// Requested inertial number I.
    #[arg(long, default_value_t = 0.1)]
    pub inertial_number: f64,
    /// `constant:<mu_p>` or `coated` (eq. 8 at eq. 13 with mu_dry = 0.5, mu_lub_inf = 0.05).
    #[arg(long, default_value = "constant:0.5")]
    pub friction: String,
    /// P/P* of the coated law.
    #[arg(long, default_value_t = 1e-3)]
    pub p_over_pstar: f64,
    /// Coating thickness b/B of the coated law.
    #[arg(long, default_value_t = 5.0)]
    pub b_tilde: f64,
    /// Width of the lubrication transition Delta L of the coated law.
    #[arg(long, default_value_t = 0.9)]
    pub delta_l: f64,
    /// Packing seed.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Worker threads.
    #[arg(long, default_value_t = 1)]
    pub threads: usize,
    /// Largest strain of the shear stage.
    #[arg(long, default_value_t = 10.0)]
    pub strain_budget: f64,
    /// Strain before the steady-state test.
    #[arg(long, default_value_t = 2.0)]
    pub min_strain: f64,
    /// Averaging window (strain).
    #[arg(long, default_value_t = 2.0)]
    pub window_strain: f64,
    /// Mean grain diameter (m).
    #[arg(long, default_value_t = 1e-3)]
    pub diameter_m: f64,
    /// Cell length along x and y, in diameters.
    #[arg(long, default_value_t = 20.0)]
    pub cell_d: f64,
    /// Layer thickness at rest, in diameters.
    #[arg(long, default_value_t = 6.0)]
    pub height_d: f64,
    /// Half-width of the uniform diameter distribution.
    #[arg(long, default_value_t = 0.1)]
    pub polydispersity: f64,
    /// Adhesive pull-off force (N); off when absent.
    #[arg(long)]
    pub pull_off_n: Option<f64>,
    /// Largest overlap tolerated during shear, as a fraction of the smaller diameter; above
    /// I ≈ 0.3 the impacts of the soft grains of the paper reach the default 0.05.
    #[arg(long, default_value_t = 0.05)]
    pub max_overlap: f64,
}

fn parse_friction(a: &DemPointArgs) -> anyhow::Result<FrictionModel> {
    let f = a.friction.trim();
    if let Some(v) = f.strip_prefix("constant:") {
        let mu: f64 = v
            .parse()
            .with_context(|| format!("--friction: `{v}` is not a number"))?;
        return Ok(FrictionModel::Constant(mu));
    }
    if f == "coated" {
        let law = sweep_physics::FrictionLaw::model(a.delta_l).context("--delta-l")?;
        return Ok(FrictionModel::Coated {
            law,
            p_over_pstar: a.p_over_pstar,
            b_tilde: a.b_tilde,
        });
    }
    bail!("--friction must be `constant:<mu_p>` or `coated`, got `{f}`")
}

pub fn run(a: DemPointArgs) -> anyhow::Result<ExitCode> {
    let cfg = ShearConfig {
        pressure_pa: a.pressure_pa,
        diameter_m: a.diameter_m,
        cell_x_d: a.cell_d,
        cell_y_d: a.cell_d,
        height_d: a.height_d,
        polydispersity: a.polydispersity,
        inertial_number: a.inertial_number,
        min_strain: a.min_strain,
        window_strain: a.window_strain,
        strain_budget: a.strain_budget,
        seed: a.seed,
        threads: a.threads,
        friction: parse_friction(&a)?,
        cohesion: a.pull_off_n.map(|f| Cohesion { pull_off_n: f }),
        max_overlap: a.max_overlap,
        ..ShearConfig::default()
    };
    match mpi_ranks_from_env() {
        Some(n) if n > 1 => run_on_ranks(&a, &cfg, n),
        _ => run_point(&a, &cfg, None).map(|line| {
            println!("{line}");
            ExitCode::SUCCESS
        }),
    }
}

/// Ranks of the MPI job this process was started in, from the launcher's environment
/// (OpenMPI's `mpirun`, MPICH/Hydra and Slurm's PMI).
fn mpi_ranks_from_env() -> Option<usize> {
    ["OMPI_COMM_WORLD_SIZE", "PMI_SIZE", "PMIX_SIZE"]
        .iter()
        .find_map(|k| std::env::var(k).ok()?.parse().ok())
}

/// `mpirun -n N sweep dem-point ...`: one point, one slab per rank; rank 0 prints the line.
#[cfg(feature = "mpi")]
fn run_on_ranks(a: &DemPointArgs, cfg: &ShearConfig, n: usize) -> anyhow::Result<ExitCode> {
    let out = sweep_mpi::dem::with_world(|x, rank| {
        let r = run_point(a, cfg, Some(x));
        (rank, r)
    })
    .context("starting MPI")?;
    match out {
        (0, Ok(mut line)) => {
            line["ranks"] = serde_json::json!(n);
            println!("{line}");
            Ok(ExitCode::SUCCESS)
        }
        (_, Ok(_)) => Ok(ExitCode::SUCCESS),
        // Every rank stops with the same error. Each says so before exiting: mpirun may kill
        // rank 0 as soon as another rank exits non-zero, before rank 0 has printed.
        (0, Err(e)) => Err(e),
        (rank, Err(e)) => {
            eprintln!("Error (rank {rank} of {n}): {e:#}");
            Ok(ExitCode::FAILURE)
        }
    }
}

#[cfg(not(feature = "mpi"))]
fn run_on_ranks(_: &DemPointArgs, _: &ShearConfig, n: usize) -> anyhow::Result<ExitCode> {
    bail!(
        "started as one of {n} MPI ranks, but this sweep was built without MPI: every rank would run the whole point; rebuild with `cargo build --release --features mpi` or run without mpirun"
    )
}

/// Compacts and shears one point (over the ranks of `exchange` when given); the JSON line.
fn run_point(
    a: &DemPointArgs,
    cfg: &ShearConfig,
    exchange: Option<Arc<dyn Exchange>>,
) -> anyhow::Result<serde_json::Value> {
    let packing = compact_on(cfg, exchange.clone()).context("compaction")?;
    let t0 = Instant::now();
    let m = shear_on(cfg, &packing, exchange).context("shear")?;
    let shear_s = t0.elapsed().as_secs_f64();
    let mut line = serde_json::json!({
        "pressure_pa": a.pressure_pa,
        "inertial_number": a.inertial_number,
        "friction": a.friction,
        "p_over_pstar": a.p_over_pstar,
        "b_tilde": a.b_tilde,
        "delta_l": a.delta_l,
        "seed": a.seed,
        "threads": a.threads,
        "max_overlap": a.max_overlap,
        "shear_seconds": shear_s,
        "seconds_per_strain": shear_s / m.strain,
    });
    for (key, v) in measurement_json(&m, packing.phi) {
        line[key] = v;
    }
    Ok(line)
}

/// The measured fields of one DEM point as JSON (shared by `dem-point` and `calibrate`).
pub(crate) fn measurement_json(
    m: &sweep_dem::shear::ShearMeasurement,
    packing_phi: f64,
) -> serde_json::Map<String, serde_json::Value> {
    let fit = m
        .contact_fit
        .map(|f| serde_json::json!({"alpha": f.alpha, "beta": f.beta, "peak": f.peak}));
    let v = serde_json::json!({
        "mu": m.mu,
        "mu_stderr": m.mu_stderr,
        "phi": m.phi,
        "phi_stderr": m.phi_stderr,
        "i_measured": m.i_measured,
        "profile_r2": m.profile_r2,
        "mu_p_mean": m.mu_p_mean,
        "strain": m.strain,
        "steps": m.steps,
        "n_particles": m.n_particles,
        "n_flowing": m.n_flowing,
        "steady": m.steady,
        "contact_fit": fit,
        "dt_s": m.dt,
        "gap_m": m.gap_m,
        "packing_phi": packing_phi,
    });
    match v {
        serde_json::Value::Object(o) => o,
        _ => unreachable!("a JSON object literal"),
    }
}
