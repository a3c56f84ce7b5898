//! `sweep synth`: synthetic recordings from a truth model with one hidden mechanism.

use std::path::PathBuf;
use std::process::ExitCode;

use sweep_diagnose::recordings;
use sweep_diagnose::truth::{self, Campaign, Hidden, TriboHidden, TriboMaterial, TruthMaterial};

#[derive(clap::Args)]
pub struct SynthArgs {
    /// Hidden mechanism: none, contact_distribution, cohesion, coating_heterogeneity,
    /// wall_slip, particle_stiffness (rheology) or stribeck_rise, load_dependence (tribology).
    #[arg(long, default_value = "none")]
    pub mechanism: String,
    /// Strength in the mechanism's truth parameter (see docs/diagnose.md); default: the
    /// documented strength.
    #[arg(long)]
    pub strength: Option<f64>,
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Output file (.csv or .parquet).
    #[arg(long)]
    pub out: PathBuf,
    /// `rheology` (flow curves) or `tribology` (four-ball).
    #[arg(long, default_value = "rheology")]
    pub kind: String,
    /// Omit the mu_err/phi_err columns (the diagnosis then estimates them from the scatter).
    #[arg(long)]
    pub no_errors: bool,
    /// Instead of a truth model: convert DEM runs (JSON lines of
    /// `scripts/diagnose/dem-recordings.sh`; repeatable, concatenated) into flow-curve
    /// recordings. `--mechanism`, `--strength`, `--seed` and `--kind` are then ignored.
    #[arg(long)]
    pub from_dem: Vec<PathBuf>,
    /// DEM mapping: L*_inf of the coated runs (eq. 10), checked against each line's P/P*.
    #[arg(long, default_value_t = 1.5e-6)]
    pub dem_l_star_inf: f64,
    /// DEM mapping: B of eq. (4) in nm (b_tilde = b/B).
    #[arg(long, default_value_t = 100.0)]
    pub dem_b_nm: f64,
    /// DEM mapping: F_c_inf in mN of the cohesive runs (F_c = F_c_inf (d/1 mm)(1 - exp(-b/B))).
    #[arg(long, default_value_t = 2.0)]
    pub dem_fc_inf_mn: f64,
}

fn from_dem(args: &SynthArgs) -> anyhow::Result<ExitCode> {
    use sweep_diagnose::dem::{read_dem_runs, DemMapping};
    for (name, v) in [
        ("--dem-l-star-inf", args.dem_l_star_inf),
        ("--dem-b-nm", args.dem_b_nm),
        ("--dem-fc-inf-mn", args.dem_fc_inf_mn),
    ] {
        if !(v.is_finite() && v > 0.0) {
            anyhow::bail!("{name} {v}: must be finite and > 0");
        }
    }
    let map = DemMapping {
        l_star_inf: args.dem_l_star_inf,
        b_scale: args.dem_b_nm * 1e-9,
        fc_inf: args.dem_fc_inf_mn * 1e-3,
        ..DemMapping::default()
    };
    let paths: Vec<&std::path::Path> = args.from_dem.iter().map(PathBuf::as_path).collect();
    let c = read_dem_runs(&paths, &map)?;
    recordings::write_rheo(&args.out, &c.points, !args.no_errors)?;
    println!(
        "wrote {} flow-curve points from DEM runs to {} ({} not steady within their strain budget, kept: {})",
        c.points.len(),
        args.out.display(),
        c.unsteady.len(),
        c.unsteady.join(", ")
    );
    for s in &c.skipped {
        println!(
            "skipped {} line {} ({}): {}",
            s.file, s.line, s.key, s.reason
        );
    }
    Ok(ExitCode::SUCCESS)
}

pub fn run(args: SynthArgs) -> anyhow::Result<ExitCode> {
    if !args.from_dem.is_empty() {
        return from_dem(&args);
    }
    match args.kind.as_str() {
        "rheology" => {
            let x = args
                .strength
                .or_else(|| Hidden::documented_strength(&args.mechanism))
                .unwrap_or(0.0);
            let hidden = Hidden::from_name(&args.mechanism, x).ok_or_else(|| {
                anyhow::anyhow!("--mechanism {}: unknown rheology mechanism", args.mechanism)
            })?;
            if !(x.is_finite() && x >= 0.0) {
                anyhow::bail!("--strength {x}: must be finite and >= 0");
            }
            let pts = truth::synth_rheology(
                hidden,
                &TruthMaterial::default(),
                &Campaign::default(),
                args.seed,
            );
            recordings::write_rheo(&args.out, &pts, !args.no_errors)?;
            println!(
                "wrote {} flow-curve points ({} x = {x}, seed {}) to {}",
                pts.len(),
                hidden.name(),
                args.seed,
                args.out.display()
            );
        }
        "tribology" => {
            let x = args
                .strength
                .or_else(|| TriboHidden::documented_strength(&args.mechanism))
                .unwrap_or(0.0);
            let hidden = TriboHidden::from_name(&args.mechanism, x).ok_or_else(|| {
                anyhow::anyhow!(
                    "--mechanism {}: unknown tribology mechanism",
                    args.mechanism
                )
            })?;
            let pts = truth::synth_tribology(hidden, &TriboMaterial::default(), args.seed);
            recordings::write_tribo(&args.out, &pts, !args.no_errors)?;
            println!(
                "wrote {} four-ball points ({} x = {x}, seed {}) to {}",
                pts.len(),
                hidden.name(),
                args.seed,
                args.out.display()
            );
        }
        other => anyhow::bail!("--kind {other}: expected rheology or tribology"),
    }
    Ok(ExitCode::SUCCESS)
}
