# A cluster profile for `sweep submit GRID --slurm deploy/slurm/example.profile.yaml`.
# Keys are flat; see `crates/cli/src/cmd/slurm.rs` or docs/clusters.md for all of them.
partition: compute
account: my-project
nodes: 2
ntasks_per_node: 32          # one `sweep worker` per task
time: "12:00:00"
signal_seconds: 600          # drain 10 minutes before the walltime, then requeue
mode: workers
port: 50051
binary: /opt/sweep/bin/sweep
modules:
  - gcc/12
setup:
  - export RUST_LOG=info
