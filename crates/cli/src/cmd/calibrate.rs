//! `sweep calibrate` (not yet implemented).

use std::process::ExitCode;

#[derive(clap::Args)]
pub struct CalibrateArgs {}

pub fn run(_args: CalibrateArgs) -> anyhow::Result<ExitCode> {
    anyhow::bail!("`sweep calibrate` is not implemented yet")
}
