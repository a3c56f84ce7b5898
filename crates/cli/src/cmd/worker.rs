//! `sweep worker` (not yet implemented).

use std::process::ExitCode;

#[derive(clap::Args)]
pub struct WorkerArgs {}

pub fn run(_args: WorkerArgs) -> anyhow::Result<ExitCode> {
    anyhow::bail!("`sweep worker` is not implemented yet")
}
