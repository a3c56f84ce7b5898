//! `sweep coordinator` (not yet implemented).

use std::process::ExitCode;

#[derive(clap::Args)]
pub struct CoordinatorArgs {}

pub fn run(_args: CoordinatorArgs) -> anyhow::Result<ExitCode> {
    anyhow::bail!("`sweep coordinator` is not implemented yet")
}
