#!/bin/sh
# LAMMPS side of the DEM benchmark (docs/dem.md). Builds the cell, compacts it once, then runs
# the timed shear REPEATS times and prints one JSON line per run with the same figures as
# `sweep bench dem`.  Usage: scripts/lammps/bench.sh [STRAIN] [REPEATS] [WORKDIR]
# Damping: the inputs default to damp_coeff = -0.070025 (tsuji prefactor 1.635118 = ours for
# e = 0.2, docs/dem/lammps-damping.md); DAMP_COEFF=0.2 scripts/lammps/bench.sh ... reproduces the
# earlier runs (prefactor 0.7203, e = 0.43). compacted.restart is reused when present in WORKDIR,
# so use a fresh WORKDIR per damping.
set -eu
DAMP_COEFF=${DAMP_COEFF:--0.070025}
STRAIN=${1:-0.5}
REPEATS=${2:-3}
WORK=${3:-/tmp/sweep-lammps-bench}
HERE=$(cd "$(dirname "$0")" && pwd)
mkdir -p "$WORK"
cd "$WORK"
[ -f cell.data ] || python3 "$HERE/make_cell.py" cell.data 1 >/dev/null
[ -f compacted.restart ] || lmp -in "$HERE/in.compact" -var data cell.data -var damp_coeff "$DAMP_COEFF" -log compact.log >/dev/null
NFLOW=$(awk '/atoms/{print; exit}' cell.data >/dev/null; grep -c '^[0-9]* 1 ' cell.data)
i=0
while [ "$i" -lt "$REPEATS" ]; do
  lmp -in "$HERE/in.shear_bench" -var strain "$STRAIN" -var damp_coeff "$DAMP_COEFF" -log shear.log >/dev/null
  awk -v strain="$STRAIN" -v nflow="$NFLOW" '
    /^Loop time of/ { t = $4; n = $9 }
    END { printf "{\"bench\":\"dem-lammps\",\"threads\":1,\"strain\":%s,\"seconds\":%s,\"seconds_per_strain\":%.6g,\"flowing_particle_steps_per_s\":%.6g,\"n_flowing\":%d,\"dt_s\":2e-6,\"steps\":%d}\n", strain, t, t/strain, nflow*n/t, nflow, n }' shear.log
  i=$((i + 1))
done
