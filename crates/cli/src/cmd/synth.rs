//! `sweep synth` (not yet implemented).

use std::process::ExitCode;

#[derive(clap::Args)]
pub struct SynthArgs {}

pub fn run(_args: SynthArgs) -> anyhow::Result<ExitCode> {
    anyhow::bail!("`sweep synth` is not implemented yet")
}
