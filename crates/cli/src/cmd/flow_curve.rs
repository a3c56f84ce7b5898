//! `sweep flow-curve` (not yet implemented).

use std::process::ExitCode;

#[derive(clap::Args)]
pub struct FlowCurveArgs {}

pub fn run(_args: FlowCurveArgs) -> anyhow::Result<ExitCode> {
    anyhow::bail!("`sweep flow-curve` is not implemented yet")
}
