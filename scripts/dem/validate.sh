#!/bin/sh
# Long DEM validations of issue 6 item 5 (constant mu_p branches), committed under docs/dem/.
#   scripts/dem/validate.sh [OUT] [STRAIN_BUDGET] [I-LIST] [MU-LIST]
# Each line of OUT is the JSON of one `sweep dem-point` (20d x 20d x 6d cell, d = 1 mm,
# P = 1000 Pa, seed 1), prefixed by the command that produced it.
# Expected (published DEM of frictional spheres, see docs/dem.md): mu_p = 0.5 -> mu(I -> 0)
# ~0.36-0.39, phi ~0.58-0.59, mu rising with I; mu_p = 0.05 -> lower mu, denser.
set -eu
OUT=${1:-docs/dem/validation.jsonl}
BUDGET=${2:-10}
ILIST=${3:-"0.1 0.3 0.03"}
MULIST=${4:-"0.5 0.05"}
SWEEP=${SWEEP:-sweep}
THREADS=${THREADS:-2}
for mu in $MULIST; do
  for i in $ILIST; do
    cmd="$SWEEP dem-point --pressure-pa 1000 --inertial-number $i --friction constant:$mu --seed 1 --threads $THREADS --strain-budget $BUDGET"
    line=$($cmd)
    printf '{"command":"%s","result":%s}\n' "$cmd" "$line" >>"$OUT"
    echo "$line"
  done
done
