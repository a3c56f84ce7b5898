//! `sweep atlas DIR [--out ATLAS_DIR]`: assemble the per-point results under DIR into one atlas
//! (deduplicated, sorted, derived flow-curve columns), with figures and `index.html`.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;

#[derive(clap::Args)]
pub struct AtlasArgs {
    /// Results directory (searched recursively; several sweeps may share it).
    pub dir: PathBuf,
    /// Atlas directory (default: DIR/atlas).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Write only atlas.parquet and manifest.json, no figures or index.html.
    #[arg(long)]
    pub no_figures: bool,
    /// Re-read every part file instead of reusing the previous atlas for unchanged ones
    /// (the result is the same byte for byte).
    #[arg(long)]
    pub full: bool,
}

pub fn run(args: AtlasArgs) -> anyhow::Result<ExitCode> {
    let opts = sweep_atlas::AtlasOptions {
        results_dir: args.dir.clone(),
        out_dir: args.out.clone(),
        figures: !args.no_figures,
        incremental: !args.full,
    };
    let rep = sweep_atlas::build(&opts)
        .with_context(|| format!("building the atlas of {}", args.dir.display()))?;
    println!(
        "atlas: {} ({} rows, {} flow curves; {} part files: {} read, {} reused; {} duplicate rows dropped)",
        rep.atlas_path.display(),
        rep.rows,
        rep.curves,
        rep.files,
        rep.files_read,
        rep.files_reused,
        rep.duplicates
    );
    let phases: Vec<String> = rep
        .phase_seconds
        .iter()
        .map(|(name, s)| format!("{name} {s:.2} s"))
        .collect();
    println!("time: {}", phases.join(", "));
    if !rep.figures.is_empty() {
        let n = rep.figures.iter().filter(|f| f.ends_with(".png")).count();
        println!(
            "figures: {n} (PNG + SVG) under {}; open {}",
            rep.out_dir.join("figures").display(),
            rep.out_dir.join("index.html").display()
        );
    }
    Ok(ExitCode::SUCCESS)
}
