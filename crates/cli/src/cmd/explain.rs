//! `sweep explain POINT_ID [--out DIR] [--grid GRID]`: what a point id was built from.
//!
//! With `--grid`, the grid's expansion is searched for the id. Otherwise the results under
//! `--out` are searched (key columns only), the grid is rebuilt from the file's metadata, and
//! the id is recomputed from the canonical fields to show they match.

use anyhow::{bail, Context};
use std::path::PathBuf;
use std::process::ExitCode;
use sweep_grid::{Grid, PointId};

#[derive(clap::Args)]
pub struct ExplainArgs {
    /// A point id (32 hex characters).
    pub point_id: String,
    /// Results directory to look the id up in.
    #[arg(long, default_value = "results")]
    pub out: PathBuf,
    /// Search this grid's expansion instead of the results.
    #[arg(long)]
    pub grid: Option<PathBuf>,
}

pub fn run(args: ExplainArgs) -> anyhow::Result<ExitCode> {
    let id = PointId::from_hex(&args.point_id.to_ascii_lowercase())?;
    if let Some(g) = &args.grid {
        let grid = Grid::from_file(g)?;
        for p in grid.iter() {
            if grid.point_id(&p) == id {
                let mut v = serde_json::to_value(grid.canonical(&p))?;
                v["grid"] = serde_json::json!(g.display().to_string());
                v["index"] = serde_json::json!(p.index);
                println!("{}", serde_json::to_string_pretty(&v)?);
                return Ok(ExitCode::SUCCESS);
            }
        }
        bail!("point {id} is not in the expansion of {}", g.display());
    }
    let files = sweep_store::list_parts(&args.out)?;
    if files.is_empty() {
        bail!("no results files under {}", args.out.display());
    }
    for f in files {
        let keys = match sweep_store::read_keys(&f) {
            Ok(k) => k,
            Err(e) => {
                eprintln!("warning: {e}; skipped");
                continue;
            }
        };
        let Some(r) = keys.point_id.iter().position(|x| *x == id.0) else {
            continue;
        };
        let meta = sweep_store::read_file_meta(&f)?;
        let (model, c) = (
            keys.model[r],
            [
                keys.p_over_pstar[r],
                keys.b_tilde[r],
                keys.delta_l[r],
                keys.i[r],
            ],
        );
        let file_label = format!("{} (metadata sweep.grid_yaml)", f.display());
        let rebuilt = Grid::parse(&meta.grid_yaml, &file_label, std::path::Path::new("."))
            .context("rebuilding the grid stored in the results file")?;
        let point = rebuilt
            .find(model, c[0], c[1], c[2], c[3])
            .with_context(|| {
                format!(
                    "{}: the row's coordinates are not on the stored grid",
                    f.display()
                )
            })?;
        let canon = rebuilt.canonical(&point);
        let mut v = serde_json::to_value(&canon)?;
        v["verified"] = serde_json::json!(canon.point_id == id.to_hex());
        v["file"] = serde_json::json!(f.display().to_string());
        v["sweep"] = serde_json::json!(meta.grid_name);
        v["code_version"] = serde_json::json!(meta.code_version);
        println!("{}", serde_json::to_string_pretty(&v)?);
        return Ok(if canon.point_id == id.to_hex() {
            ExitCode::SUCCESS
        } else {
            ExitCode::FAILURE
        });
    }
    bail!("point {id} has no row under {}", args.out.display())
}
