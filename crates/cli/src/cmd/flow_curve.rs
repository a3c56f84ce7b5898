//! `sweep flow-curve`: print one mean-field flow curve, log-spaced in I.
//!
//! Interface (scripts depend on it):
//! `sweep flow-curve --p-over-pstar X --b-tilde Y --delta-l Z [--model meanfield|meanfield_ext]
//! [--i-min A --i-max B --n N] [--format csv|json] [--mu-dry M --mu-lub-inf L]`.
//! CSV has the header `I,mu,phi,mu_p_eff`; numbers are printed in Rust's shortest round-trip form.

use std::io::Write;
use std::process::ExitCode;

use anyhow::Context;
use sweep_physics::{Closure, ContactDistribution, ExtendedMeanField, FlowPoint, FrictionLaw, MeanField};

/// Which model evaluates the curve.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Model {
    /// Basic mean-field model, eqs. (9), (8), (11)–(12).
    #[value(name = "meanfield")]
    Meanfield,
    /// Extended mean-field model of Appendix A, eqs. (S1)–(S3).
    #[value(name = "meanfield_ext")]
    MeanfieldExt,
}

/// Output format.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Format {
    /// `I,mu,phi,mu_p_eff` with a header line.
    Csv,
    /// One JSON object with the parameters and a `points` array.
    Json,
}

#[derive(clap::Args)]
pub struct FlowCurveArgs {
    /// Dimensionless pressure P/P* (> 0).
    #[arg(long = "p-over-pstar")]
    pub p_over_pstar: f64,
    /// Dimensionless coating thickness b̃ = b/B (>= 0).
    #[arg(long = "b-tilde")]
    pub b_tilde: f64,
    /// Width ΔL of the lubrication transition (> 0).
    #[arg(long = "delta-l")]
    pub delta_l: f64,
    /// Model.
    #[arg(long, value_enum, default_value = "meanfield")]
    pub model: Model,
    /// Smallest inertial number (> 0).
    #[arg(long = "i-min", default_value_t = 1e-3)]
    pub i_min: f64,
    /// Largest inertial number (>= i-min).
    #[arg(long = "i-max", default_value_t = 1.0)]
    pub i_max: f64,
    /// Number of log-spaced points (>= 1).
    #[arg(long, default_value_t = 31)]
    pub n: usize,
    /// Output format.
    #[arg(long, value_enum, default_value = "csv")]
    pub format: Format,
    /// Dry friction μ_dry (model default 0.5, Section 6).
    #[arg(long = "mu-dry", default_value_t = sweep_physics::defaults::MODEL_MU_DRY)]
    pub mu_dry: f64,
    /// Thick-coating friction μ_lub∞ (model default 0.05, Section 6).
    #[arg(long = "mu-lub-inf", default_value_t = sweep_physics::defaults::MODEL_MU_LUB_INF)]
    pub mu_lub_inf: f64,
}

/// The log-spaced inertial numbers of the curve (n = 1 gives `i_min`).
pub fn i_values(i_min: f64, i_max: f64, n: usize) -> anyhow::Result<Vec<f64>> {
    anyhow::ensure!(i_min.is_finite() && i_min > 0.0, "--i-min must be finite and > 0 (got {i_min})");
    anyhow::ensure!(i_max.is_finite() && i_max >= i_min, "--i-max must be finite and >= --i-min (got {i_max})");
    anyhow::ensure!(n >= 1, "--n must be >= 1");
    if n == 1 {
        return Ok(vec![i_min]);
    }
    let (a, b) = (i_min.ln(), i_max.ln());
    Ok((0..n)
        .map(|k| if k == n - 1 { i_max } else { (a + (b - a) * k as f64 / (n - 1) as f64).exp() })
        .collect())
}

pub fn run(args: FlowCurveArgs) -> anyhow::Result<ExitCode> {
    let law = FrictionLaw::new(args.mu_dry, args.mu_lub_inf, args.delta_l).context("friction law")?;
    let base = MeanField::new(law, Closure::paper_default());
    let is = i_values(args.i_min, args.i_max, args.n)?;
    let points: Vec<(f64, FlowPoint)> = match args.model {
        Model::Meanfield => is
            .iter()
            .map(|&i| base.eval(i, args.p_over_pstar, args.b_tilde).map(|p| (i, p)))
            .collect::<Result<_, _>>()?,
        Model::MeanfieldExt => {
            let ext = ExtendedMeanField::new(base, ContactDistribution::default())?;
            is.iter()
                .map(|&i| ext.eval(i, args.p_over_pstar, args.b_tilde).map(|p| (i, p)))
                .collect::<Result<_, _>>()?
        }
    };
    let stdout = std::io::stdout();
    let mut out = std::io::BufWriter::new(stdout.lock());
    match args.format {
        Format::Csv => {
            writeln!(out, "I,mu,phi,mu_p_eff")?;
            for (i, p) in &points {
                writeln!(out, "{},{},{},{}", i, p.mu, p.phi, p.mu_p_eff)?;
            }
        }
        Format::Json => {
            let model = match args.model {
                Model::Meanfield => "meanfield",
                Model::MeanfieldExt => "meanfield_ext",
            };
            let pts: Vec<serde_json::Value> = points
                .iter()
                .map(|(i, p)| serde_json::json!({"I": i, "mu": p.mu, "phi": p.phi, "mu_p_eff": p.mu_p_eff}))
                .collect();
            let doc = serde_json::json!({
                "model": model,
                "p_over_pstar": args.p_over_pstar,
                "b_tilde": args.b_tilde,
                "delta_l": args.delta_l,
                "mu_dry": args.mu_dry,
                "mu_lub_inf": args.mu_lub_inf,
                "points": pts,
            });
            writeln!(out, "{}", serde_json::to_string_pretty(&doc)?)?;
        }
    }
    out.flush()?;
    Ok(ExitCode::SUCCESS)
}
