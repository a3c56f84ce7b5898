//! `sweep submit` (not yet implemented).

use std::process::ExitCode;

#[derive(clap::Args)]
pub struct SubmitArgs {}

pub fn run(_args: SubmitArgs) -> anyhow::Result<ExitCode> {
    anyhow::bail!("`sweep submit` is not implemented yet")
}
