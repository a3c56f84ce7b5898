//! `sweep diagnose`: calibrate, locate the mismatch, name the missing physics, model it.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use sweep_diagnose::models::BaseKind;
use sweep_diagnose::recordings::{self, Recordings};
use sweep_diagnose::report;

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
    /// Width of the contact lubrication transition ΔL, from tribology (held fixed).
    #[arg(long, default_value_t = 0.9)]
    pub delta_l: f64,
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
                "meanfield" => BaseKind::MeanField,
                "meanfield_ext" => BaseKind::MeanFieldExt,
                other => {
                    let p = std::path::Path::new(other);
                    if p.is_dir() {
                        anyhow::bail!(
                            "--model {other}: diagnosing against an atlas directory is not supported yet; use meanfield or meanfield_ext"
                        );
                    }
                    anyhow::bail!("--model {other}: expected meanfield, meanfield_ext or an existing atlas directory");
                }
            };
            let (pb, d) = sweep_diagnose::rheo::diagnose_rheology(
                r.points.clone(),
                kind,
                args.delta_l,
                !args.wald,
            )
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
