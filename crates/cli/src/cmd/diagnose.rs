//! `sweep diagnose` (not yet implemented).

use std::process::ExitCode;

#[derive(clap::Args)]
pub struct DiagnoseArgs {}

pub fn run(_args: DiagnoseArgs) -> anyhow::Result<ExitCode> {
    anyhow::bail!("`sweep diagnose` is not implemented yet")
}
