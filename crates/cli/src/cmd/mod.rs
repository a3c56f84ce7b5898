//! One module per subcommand; each owns its arguments and returns an exit code.
pub mod atlas;
pub mod bench;
pub mod calibrate;
pub mod coordinator;
pub mod dem_point;
pub mod diagnose;
pub mod explain;
pub mod flow_curve;
pub mod mpi;
pub mod slurm;
pub mod status;
pub mod submit;
pub mod synth;
pub mod worker;
