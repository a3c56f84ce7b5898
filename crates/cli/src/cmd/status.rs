//! `sweep status` (not yet implemented).

use std::process::ExitCode;

#[derive(clap::Args)]
pub struct StatusArgs {}

pub fn run(_args: StatusArgs) -> anyhow::Result<ExitCode> {
    anyhow::bail!("`sweep status` is not implemented yet")
}
