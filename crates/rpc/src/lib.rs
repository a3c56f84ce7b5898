//! The sweep.v1 gRPC service: coordinator, worker, leases, journal, auth.
//!
//! * [`coordinator`]: the queue. Sweeps are expanded lazily (a cursor over grid indices, a
//!   bitmap of points with a result, a queue of re-queued index ranges), leases carry index
//!   ranges and expire after a time-to-live, results are buffered and written as Parquet part
//!   files by `sweep-store`. At `SubmitSweep` the coordinator reconciles with the output
//!   directory: points already on disk are done (the results on disk are the truth; there is
//!   no other journal).
//! * [`worker`]: the pull loop (register, lease, evaluate, complete) with heartbeats on their
//!   own task.
//! * [`auth`]: the shared token (`authorization: Bearer <token>` metadata) and TLS options.
//!
//! The protocol is `proto/sweep/v1/sweep.proto`, compiled by `build.rs` with `protox`
//! (no `protoc` needed).

pub mod auth;
pub mod client;
pub mod coordinator;
mod state;
pub mod worker;

/// Generated protocol code (package `sweep.v1`).
#[allow(missing_docs, clippy::all, clippy::pedantic)]
pub mod pb {
    tonic::include_proto!("sweep.v1");
}

/// Maximum gRPC message size accepted or sent (bytes). Leases are index ranges and result
/// batches are a few hundred kB, so this is headroom, not a design size.
pub const MAX_MESSAGE_BYTES: usize = 64 << 20;

/// The one error type of `sweep-rpc`.
#[derive(Debug, thiserror::Error)]
pub enum RpcError {
    /// Connecting or serving failed.
    #[error("transport: {0}")]
    Transport(#[from] tonic::transport::Error),
    /// A call returned an error status.
    #[error("{:?}: {}", .0.code(), .0.message())]
    Status(#[from] tonic::Status),
    /// The grid was refused.
    #[error(transparent)]
    Grid(#[from] sweep_grid::GridError),
    /// Results or closure tables could not be read or written.
    #[error(transparent)]
    Store(#[from] sweep_store::StoreError),
    /// The models could not be prepared.
    #[error(transparent)]
    Model(#[from] sweep_models::ModelError),
    /// Security configuration (token, TLS files).
    #[error("security: {0}")]
    Security(String),
    /// Listening failed.
    #[error("{addr}: cannot listen: {source}")]
    Listen {
        /// The address.
        addr: String,
        /// The OS error.
        #[source]
        source: std::io::Error,
    },
    /// The peer sent something inconsistent.
    #[error("protocol: {0}")]
    Protocol(String),
}
