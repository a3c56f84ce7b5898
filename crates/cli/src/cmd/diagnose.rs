//! `sweep diagnose`: calibrate, locate the mismatch, name the missing physics, model it.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use sweep_diagnose::models::BaseKind;
use sweep_diagnose::recordings::{self, Recordings};
use sweep_diagnose::report;
use sweep_diagnose::rheo::RheoProblem;

#[derive(clap::Args)]
pub struct DiagnoseArgs {
    /// Recordings (CSV or .parquet): flow curves (P_Pa, I, mu, phi, b_nm, d_mm), raw rheometer
    /// logs, four-ball data (F_n_N, V_m_s, mu_p, b_nm, d_mm) or raw four-ball logs.
    #[arg(long)]
    pub recordings: PathBuf,
    /// Base model for flow curves: meanfield, meanfield_ext, or an atlas directory.
    #[arg(long, default_value = "meanfield")]
    pub model: String,
    /// Write DIR/index.html with figures.
    #[arg(long)]
    pub report: Option<PathBuf>,
    /// Write the JSON report here.
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Skip rows with a bad cell (reported) instead of failing.
    #[arg(long)]
    pub skip_bad_rows: bool,
    /// Width of the contact lubrication transition ΔL, from tribology (held fixed; without it ΔL
    /// is fitted). With an atlas base: the ΔL at which the atlas is read (default: its only level).
    #[arg(long)]
    pub delta_l: Option<f64>,
    /// A closure table (CSV or Parquet: mu_p, mu_c, mu_d, I0, phi_c, phi_m, e.g. from `sweep calibrate`) to
    /// use instead of calibrating the closure's end values: the base model then has 2 free
    /// parameters (log10 L*_inf, log10 B). Mean-field bases only.
    #[arg(long)]
    pub closure: Option<PathBuf>,
    /// With an atlas base holding several models (meanfield, meanfield_ext, dem): which one.
    #[arg(long)]
    pub atlas_model: Option<String>,
    /// Wald intervals only (skip the profile-likelihood interval of the accepted parameter).
    #[arg(long)]
    pub wald: bool,
}

pub fn run(args: DiagnoseArgs) -> anyhow::Result<ExitCode> {
    let recs = recordings::read(&args.recordings, args.skip_bad_rows)?;
    let source = args.recordings.display().to_string();
    let (diag, errors, skipped, figures) = match recs {
        Recordings::Rheology(r) => {
            let kind = match args.model.as_str() {
                "meanfield" => Some(BaseKind::MeanField),
                "meanfield_ext" => Some(BaseKind::MeanFieldExt),
                other if std::path::Path::new(other).is_dir() => None,
                other => anyhow::bail!(
                    "--model {other}: expected meanfield, meanfield_ext or an existing atlas directory"
                ),
            };
            let pb = match (kind, &args.closure) {
                (Some(kind), Some(path)) => {
                    // The loader the grids' `closure:` uses (CSV or Parquet, rows checked).
                    let closure = sweep_store::load_closure(path)
                        .with_context(|| format!("--closure {}", path.display()))?;
                    RheoProblem::with_closure(
                        kind,
                        args.delta_l,
                        closure,
                        &path.display().to_string(),
                        r.points.clone(),
                    )
                }
                (None, Some(_)) => anyhow::bail!(
                    "--closure applies to the meanfield and meanfield_ext bases; an atlas has its own closure"
                ),
                (Some(kind), None) => RheoProblem::new(kind, args.delta_l, r.points.clone()),
                (None, None) => {
                    let table = sweep_diagnose::atlas_base::AtlasTable::load(
                        std::path::Path::new(&args.model),
                        args.atlas_model.as_deref(),
                        args.delta_l,
                    )
                    .with_context(|| format!("--model {}", args.model))?;
                    RheoProblem::with_atlas(table, r.points.clone())
                }
            }
            .with_context(|| format!("diagnosing {source}"))?
            .with_error_dof(r.errors.estimated_dof());
            let d = pb
                .run(!args.wald)
                .with_context(|| format!("diagnosing {source}"))?;
            let figs = if args.report.is_some() {
                pb.figures(&d)?
            } else {
                Vec::new()
            };
            (d, r.errors, r.skipped, figs)
        }
        Recordings::Tribology(t) => {
            if args.model != "meanfield" {
                eprintln!(
                    "note: four-ball recordings are diagnosed against eq. (8); --model {} ignored",
                    args.model
                );
            }
            let (pb, d) = sweep_diagnose::tribo::diagnose_tribology(t.points.clone(), !args.wald)
                .with_context(|| format!("diagnosing {source}"))?;
            let figs = if args.report.is_some() {
                pb.figures(&d)?
            } else {
                Vec::new()
            };
            (d, t.errors, t.skipped, figs)
        }
    };
    print!("{}", report::summary_text(&diag, &errors, &skipped));
    if let Some(dir) = &args.report {
        report::write_html(dir, &diag, &errors, &skipped, &figures, &source)?;
        println!("report: {}", dir.join("index.html").display());
    }
    if let Some(path) = &args.json {
        let mut v = serde_json::to_value(&diag)?;
        v["recordings"] = serde_json::json!(source);
        v["errors"] = serde_json::to_value(&errors)?;
        v["skipped_rows"] = serde_json::to_value(&skipped)?;
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        }
        std::fs::write(path, serde_json::to_string_pretty(&v)? + "\n")
            .with_context(|| format!("writing {}", path.display()))?;
    }
    Ok(ExitCode::SUCCESS)
}
