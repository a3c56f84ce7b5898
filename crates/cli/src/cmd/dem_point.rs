//! `sweep dem-point` (not yet implemented).

use std::process::ExitCode;

#[derive(clap::Args)]
pub struct DemPointArgs {}

pub fn run(_args: DemPointArgs) -> anyhow::Result<ExitCode> {
    anyhow::bail!("`sweep dem-point` is not implemented yet")
}
