//! `sweep atlas` (not yet implemented).

use std::process::ExitCode;

#[derive(clap::Args)]
pub struct AtlasArgs {}

pub fn run(_args: AtlasArgs) -> anyhow::Result<ExitCode> {
    anyhow::bail!("`sweep atlas` is not implemented yet")
}
