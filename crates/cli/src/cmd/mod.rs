//! One module per subcommand; each owns its arguments and returns an exit code.
pub mod submit;
pub mod coordinator;
pub mod worker;
pub mod status;
pub mod explain;
pub mod flow_curve;
pub mod atlas;
pub mod bench;
pub mod dem_point;
pub mod calibrate;
pub mod diagnose;
pub mod synth;
pub mod mpi;
pub mod slurm;
