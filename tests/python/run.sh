#!/usr/bin/env bash
# Downstream readers of the atlas: builds `sweep`, runs a small grid through `sweep submit`,
# assembles it with `sweep atlas`, then reads the atlas with pyarrow, pandas, polars and DuckDB
# (tests/python/test_readers.py) and runs the example analysis (examples/analyse_atlas.py).
#
#   bash tests/python/run.sh
#
# Environment: CARGO_TARGET_DIR (default: target), ATLAS_VENV (default: $CARGO_TARGET_DIR/python-venv),
# SWEEP_ATLAS_FIXTURE=1 to write the part files with the atlas crate's fixture writer instead of
# `sweep submit` (for developing the atlas without the orchestration).
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
root="$(cd "$here/../.." && pwd)"
cd "$root"
target="${CARGO_TARGET_DIR:-$root/target}"
export CARGO_TARGET_DIR="$target"
venv="${ATLAS_VENV:-$target/python-venv}"

if [ ! -x "$venv/bin/python" ]; then
    python3 -m venv "$venv"
fi
"$venv/bin/python" -m pip install --quiet --disable-pip-version-check -r "$here/requirements.txt"

cargo build --quiet -p sweep-cli --bin sweep
cargo build --quiet -p sweep-atlas --example mf_fixture
sweep="$target/debug/sweep"
probe="$target/debug/examples/mf_fixture"

work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
results="$work/results"
if [ "${SWEEP_ATLAS_FIXTURE:-0}" = "1" ]; then
    echo "run.sh: SWEEP_ATLAS_FIXTURE=1: part files from the fixture writer, not sweep submit"
    "$probe" write "$results" meanfield >/dev/null
    "$probe" write "$results" meanfield_ext >/dev/null
else
    "$sweep" submit "$here/small-grid.yaml" --out "$results" --workers 2 --no-progress
fi
"$sweep" atlas "$results"
test -f "$results/atlas/atlas.parquet"
test -f "$results/atlas/index.html"

ATLAS_DIR="$results/atlas" MF_PROBE="$probe" "$venv/bin/python" -m pytest -q -p no:cacheprovider "$here/test_readers.py"
MPLBACKEND=Agg "$venv/bin/python" "$root/examples/analyse_atlas.py" "$results/atlas/atlas.parquet" --out "$work/analysis.png"
test -s "$work/analysis.png"
echo "run.sh: downstream readers OK"
