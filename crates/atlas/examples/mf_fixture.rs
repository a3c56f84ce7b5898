//! Mean-field fixtures for the atlas and its downstream readers.
//!
//! ```text
//! cargo run -p sweep-atlas --example mf_fixture -- write DIR [meanfield|meanfield_ext]
//!     writes part files (results schema version 1) for the paper's Fig. 5 (or 8) families
//!     under DIR/<sweep>/part-00000.parquet, computed with sweep-physics
//! cargo run -p sweep-atlas --example mf_fixture -- probe MODEL P_over_Pstar b_tilde delta_L I
//!     prints `mu phi mu_p_eff` (17 significant digits) straight from sweep-physics, the
//!     reference the Python reader test compares the atlas with
//! cargo run -p sweep-atlas --example mf_fixture -- atlas DIR
//!     the library call behind `sweep atlas DIR` (for developing the figures without the CLI)
//! ```
//! Only for tests and for developing before the orchestration writes results; real atlases come
//! from `sweep submit`.

use std::path::Path;
use std::process::ExitCode;

use sweep_atlas::fixture::{self, PartRow};
use sweep_physics::{
    Closure, ContactDistribution, ExtendedMeanField, FlowPoint, FrictionLaw, MeanField,
};

fn eval(model: &str, p: f64, b: f64, dl: f64, i: f64) -> Result<FlowPoint, String> {
    let law = FrictionLaw::new(0.5, 0.05, dl).map_err(|e| e.to_string())?;
    let base = MeanField::new(law, Closure::paper_default());
    match model {
        "meanfield" => base.eval(i, p, b).map_err(|e| e.to_string()),
        "meanfield_ext" => ExtendedMeanField::new(base, ContactDistribution::default())
            .and_then(|m| m.eval(i, p, b))
            .map_err(|e| e.to_string()),
        other => Err(format!(
            "unknown model {other:?} (meanfield or meanfield_ext)"
        )),
    }
}

/// (P/P*, b̃, ΔL) of each curve of a family.
type Params = Vec<(f64, f64, f64)>;

fn write(dir: &Path, model: &str) -> Result<(), String> {
    let is: Vec<f64> = (0..31).map(|k| 10f64.powf(-3.0 + 0.1 * k as f64)).collect();
    let fig = if model == "meanfield" { "fig5" } else { "fig8" };
    let families: [(&str, Params); 3] = [
        (
            "pressure",
            [1e-7, 1e-6, 1e-5, 1e-4, 1e-3]
                .iter()
                .map(|&p| (p, 5.0, 0.9))
                .collect(),
        ),
        (
            "coating",
            [0.5, 1.0, 2.0, 5.0, 10.0]
                .iter()
                .map(|&b| (1e-5, b, 0.9))
                .collect(),
        ),
        (
            "width",
            [0.3, 0.6, 0.9, 1.5]
                .iter()
                .map(|&dl| (1e-5, 5.0, dl))
                .collect(),
        ),
    ];
    for (fam, params) in families {
        let sweep = format!("{fig}-{fam}");
        let mut rows = Vec::new();
        for (p, b, dl) in params {
            for &i in &is {
                let fp = eval(model, p, b, dl, i)?;
                let mut r = PartRow::ok(&sweep, model, p, b, dl, i, fp.mu, fp.phi);
                r.mu_p_eff = Some(fp.mu_p_eff);
                r.point_id = r.content_id();
                rows.push(r);
            }
        }
        let path = dir.join(&sweep).join("part-00000.parquet");
        fixture::write_part(&path, &rows, &fixture::meta(&sweep)).map_err(|e| e.to_string())?;
        println!("{} ({} rows)", path.display(), rows.len());
    }
    Ok(())
}

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let result = match args.first().map(String::as_str) {
        Some("write") if args.len() >= 2 => write(
            Path::new(&args[1]),
            args.get(2).map_or("meanfield", String::as_str),
        ),
        Some("probe") if args.len() == 6 => {
            let nums: Result<Vec<f64>, _> = args[2..].iter().map(|s| s.parse::<f64>()).collect();
            match nums {
                Ok(v) => eval(&args[1], v[0], v[1], v[2], v[3]).map(|fp| {
                    println!("{:.17e} {:.17e} {:.17e}", fp.mu, fp.phi, fp.mu_p_eff);
                }),
                Err(e) => Err(format!("bad number: {e}")),
            }
        }
        Some("atlas") if args.len() == 2 => sweep_atlas::build(&sweep_atlas::AtlasOptions {
            results_dir: args[1].clone().into(),
            out_dir: None,
            figures: true,
            incremental: true,
        })
        .map(|r| {
            println!(
                "{} ({} rows, {} figures)",
                r.atlas_path.display(),
                r.rows,
                r.figures.len()
            )
        })
        .map_err(|e| e.to_string()),
        _ => Err("usage: mf_fixture write DIR [MODEL] | probe MODEL P b dL I | atlas DIR".into()),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
