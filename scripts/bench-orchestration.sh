#!/usr/bin/env bash
# Orchestration benchmark (issue 3, item 8): 10^6 mean-field points through `sweep submit`
# with the embedded coordinator and local workers, end to end including the Parquet writes.
# Prints points/s and the peak resident memory of the process (coordinator + workers:
# VmHWM of /proc/self/status, and /usr/bin/time -v's maximum RSS when available).
#
#   scripts/bench-orchestration.sh [GRID] [WORKERS]
#
# The figures of the last run are in docs/orchestration.md.
set -euo pipefail
cd "$(dirname "$0")/.."
grid=${1:-sweeps/bench-1e6.yaml}
workers=${2:-$(nproc)}
cargo build --release -p sweep-cli >&2
bin=${CARGO_TARGET_DIR:-target}/release/sweep
out=$(mktemp -d "${TMPDIR:-/tmp}/sweep-bench.XXXXXX")
trap 'rm -rf "$out" "$(dirname "$out")/.$(basename "$out").staging"' EXIT
echo "machine: $(nproc) cores, $(uname -sr); grid $grid; $workers workers" >&2
run() {
  if [ -x /usr/bin/time ]; then
    /usr/bin/time -v "$bin" submit "$grid" --out "$out/results" --workers "$workers" --no-progress --report-memory 2>&1 |
      grep -E "^sweep |peak RSS|Maximum resident|Elapsed"
  else
    "$bin" submit "$grid" --out "$out/results" --workers "$workers" --no-progress --report-memory 2>&1 |
      grep -E "^sweep |peak RSS"
  fi
}
echo "== first run (every point computed and written)"
run
echo "== parts written: $(find "$out/results" -name '*.parquet' | wc -l), $(du -sh "$out/results" | cut -f1)"
echo "== second run (resume: reconcile 10^6 rows, nothing to compute)"
run
