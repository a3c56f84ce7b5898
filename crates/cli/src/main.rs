//! `sweep`: the one binary. A thin layer over the library crates: it parses arguments,
//! turns library errors into `anyhow` reports, and owns the process (exit codes, signals).

use clap::{Parser, Subcommand};

mod cmd;

#[derive(Parser)]
#[command(
    name = "sweep",
    version,
    about = "Rheology atlases of polymer-coated granular materials"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run every point of a grid: embedded coordinator and local workers by default.
    Submit(cmd::submit::SubmitArgs),
    /// Run a coordinator that workers connect to.
    Coordinator(cmd::coordinator::CoordinatorArgs),
    /// Run a worker that leases points from a coordinator.
    Worker(cmd::worker::WorkerArgs),
    /// Show each sweep's progress, leases and failures on a coordinator.
    Status(cmd::status::StatusArgs),
    /// Print what a point id was built from.
    Explain(cmd::explain::ExplainArgs),
    /// Print one mean-field flow curve.
    FlowCurve(cmd::flow_curve::FlowCurveArgs),
    /// Assemble per-point results into an atlas with figures.
    Atlas(cmd::atlas::AtlasArgs),
    /// Benchmarks that print figures.
    Bench(cmd::bench::BenchArgs),
    /// Run one DEM plane-shear point and print its measurement.
    DemPoint(cmd::dem_point::DemPointArgs),
    /// Fit the mu(I) closure table from constant-friction DEM sweeps.
    Calibrate(cmd::calibrate::CalibrateArgs),
    /// Compare recordings with a model, locate the mismatch, name and model the missing physics.
    Diagnose(cmd::diagnose::DiagnoseArgs),
    /// Write synthetic recordings from a truth model with one hidden mechanism.
    Synth(cmd::synth::SynthArgs),
    /// Run a grid over MPI ranks (needs the `mpi` feature).
    Mpi(cmd::mpi::MpiArgs),
}

fn main() -> std::process::ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Submit(a) => cmd::submit::run(a),
        Command::Coordinator(a) => cmd::coordinator::run(a),
        Command::Worker(a) => cmd::worker::run(a),
        Command::Status(a) => cmd::status::run(a),
        Command::Explain(a) => cmd::explain::run(a),
        Command::FlowCurve(a) => cmd::flow_curve::run(a),
        Command::Atlas(a) => cmd::atlas::run(a),
        Command::Bench(a) => cmd::bench::run(a),
        Command::DemPoint(a) => cmd::dem_point::run(a),
        Command::Calibrate(a) => cmd::calibrate::run(a),
        Command::Diagnose(a) => cmd::diagnose::run(a),
        Command::Synth(a) => cmd::synth::run(a),
        Command::Mpi(a) => cmd::mpi::run(a),
    };
    match result {
        Ok(code) => code,
        Err(err) => {
            eprintln!("error: {err:#}");
            std::process::ExitCode::FAILURE
        }
    }
}
