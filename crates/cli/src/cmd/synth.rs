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
}

pub fn run(args: SynthArgs) -> anyhow::Result<ExitCode> {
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
