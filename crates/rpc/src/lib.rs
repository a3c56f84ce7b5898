//! The sweep.v1 gRPC service: coordinator, worker, leases, journal, auth.
