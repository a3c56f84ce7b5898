//! `sweep mpi` (not yet implemented).

use std::process::ExitCode;

#[derive(clap::Args)]
pub struct MpiArgs {}

pub fn run(_args: MpiArgs) -> anyhow::Result<ExitCode> {
    anyhow::bail!("`sweep mpi` is not implemented yet")
}
