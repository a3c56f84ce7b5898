#!/usr/bin/env bash
# DEM-produced recordings for `sweep diagnose` (issue 8, item 4).
#
# Runs `sweep dem-point` (P_dem = 1000 Pa, d = 1 mm, 6d layer, 1 thread, niced) at the
# dimensionless states of two recording sets and appends one JSON line per point, as it finishes,
# to docs/diagnose/dem-runs-*.jsonl. Each line is
#   {"key", "set", "P_Pa", "b_nm", "d_mm", "pull_off_n", "cmd", "dem": <dem-point JSON>}
# or, for a failed run, {"key", ..., "error": "..."}; points whose key is already in the file are
# skipped, so the script can be re-run to resume. Then converts the lines to the recordings CSVs
# with `sweep synth --from-dem` (the mapping is documented in docs/diagnose.md, "DEM recordings")
# and diagnoses them (docs/diagnose/dem-*.{json,txt}, HTML reports in docs/diagnose/dem-*/).
#
# The mapping (physical label -> dimensionless DEM state), material constants
#   eta = 0.75 Pa s, rho_g = 2500 kg/m^3 (DEM and diagnose), d = 1 mm, B = 100 nm:
#   b_tilde = b/B;  P/P* = P rho_g d^4 L*inf^2/(eta b)^2 (eq. 10);  C = F_c/(P d^2).
# The rigid-grain DEM depends on P only through P/E (1e-4 here), so a recording labelled
# P = 4000 Pa is run at P_dem = 1000 Pa with the same dimensionless (I, P/P*, b_tilde, C); the
# DEM pull-off force is then C x P_dem d^2.
#   contact set: L*inf = 1.5e-6 (P/P* = 1e-3 at P = 1000 Pa, b = 100 nm), coated law (eq. 8 at
#                eq. 13, Delta L = 0.9), no cohesion.
#   cohesion set: contacts in the coated law's dry limit (P >> P*: mu_p = mu_dry = 0.5, i.e.
#                `constant:0.5`), adhesion F_c = F_c_inf (d/1 mm)(1 - exp(-b/B)), F_c_inf = 2 mN.
#   uncoated curves (b = 0, constant:0.5, no cohesion) belong to both sets.
#
# Usage: scripts/diagnose/dem-recordings.sh [SWEEP_BINARY]   (default /work/bin/sweep)
# Cost: 48 points, ~15 CPU minutes on one idle core (much longer niced on a loaded machine).
set -uo pipefail
cd "$(dirname "$0")/../.."
SWEEP="${1:-/work/bin/sweep}"
OUT=docs/diagnose
mkdir -p "$OUT" data/recordings
# 12d x 12d x 6d cell (1,013 flowing grains) and short strains: the shared machine was loaded
# (load 7-10 on 2 cores) when the committed runs were made. The first six points (I = 0.25 of the
# uncoated and contact curves) were run before this change in the default 20d x 20d cell with
# --min-strain 1 --window-strain 1.5 --strain-budget 4; each line's "cmd" records its settings.
STRAIN=(--cell-d 12 --min-strain 0.5 --window-strain 1 --strain-budget 2.5)

# run SET KEY P_LABEL B_NM PULL_OFF_N -- dem-point args...
run() {
  local set=$1 key=$2 p=$3 b=$4 fc=$5
  shift 6
  local file="$OUT/dem-runs-$set.jsonl"
  if [ -f "$file" ] && grep -q "\"key\":\"$key\"" "$file"; then
    echo "skip $key (done)"
    return
  fi
  local cmd=(nice -n 19 "$SWEEP" dem-point --threads 1 "${STRAIN[@]}" "$@")
  echo "$(date -u +%H:%M:%S) run $key: ${cmd[*]}"
  local res err
  err=$(mktemp)
  if res=$("${cmd[@]}" 2>"$err"); then
    printf '{"key":"%s","set":"%s","P_Pa":%s,"b_nm":%s,"d_mm":1,"pull_off_n":%s,"cmd":"%s","dem":%s}\n' \
      "$key" "$set" "$p" "$b" "$fc" "sweep dem-point --threads 1 ${STRAIN[*]} $*" "$res" >>"$file"
  else
    printf '{"key":"%s","set":"%s","P_Pa":%s,"b_nm":%s,"d_mm":1,"pull_off_n":%s,"cmd":"%s","error":%s}\n' \
      "$key" "$set" "$p" "$b" "$fc" "sweep dem-point --threads 1 ${STRAIN[*]} $*" \
      "$(tail -n 1 "$err" | jq -R .)" >>"$file"
  fi
  rm -f "$err"
}

# Cheap points first across all curves, so a partial run still covers every curve.
k=0
for I in 0.25 0.15 0.09 0.05; do
  k=$((k + 1))
  # Uncoated (both sets): b = 0, mu_p = mu_dry, labelled P = 1000 and 4000 Pa (two packings).
  run uncoated "u-1000-$I" 1000 0 null -- --inertial-number "$I" --friction constant:0.5 --seed $((110 + k))
  # Contact set: (P, b) -> (P/P*, b_tilde) with L*inf = 1.5e-6, B = 100 nm.
  run contact "c-1000-100-$I" 1000 100 null -- --inertial-number "$I" --friction coated \
    --p-over-pstar 1e-3 --b-tilde 1 --seed $((10 + k))
  run contact "c-1000-300-$I" 1000 300 null -- --inertial-number "$I" --friction coated \
    --p-over-pstar 1.1111111111e-4 --b-tilde 3 --seed $((20 + k))
  run contact "c-4000-100-$I" 4000 100 null -- --inertial-number "$I" --friction coated \
    --p-over-pstar 4e-3 --b-tilde 1 --seed $((30 + k))
  run contact "c-4000-300-$I" 4000 300 null -- --inertial-number "$I" --friction coated \
    --p-over-pstar 4.4444444444e-4 --b-tilde 3 --seed $((40 + k))
  # Two more pressures at b = 100 nm widen the contact set's P/P* range to 1.1e-4..1.6e-2.
  run contact "c-250-100-$I" 250 100 null -- --inertial-number "$I" --friction coated \
    --p-over-pstar 2.5e-4 --b-tilde 1 --seed $((90 + k))
  run contact "c-16000-100-$I" 16000 100 null -- --inertial-number "$I" --friction coated \
    --p-over-pstar 1.6e-2 --b-tilde 1 --seed $((130 + k))
  run uncoated "u-4000-$I" 4000 0 null -- --inertial-number "$I" --friction constant:0.5 --seed $((120 + k))
  # Cohesion set: F_c = 2 mN (1 - exp(-b/B)); C = F_c/(P d^2); DEM pull-off = C x 1 mN.
  # b = 70 nm: F_c = 1.00683 mN; b = 300 nm: F_c = 1.90043 mN.
  run cohesion "h-1000-70-$I" 1000 70 1.00683e-3 -- --inertial-number "$I" --friction constant:0.5 \
    --pull-off-n 1.00683e-3 --seed $((50 + k))
  run cohesion "h-1000-300-$I" 1000 300 1.90043e-3 -- --inertial-number "$I" --friction constant:0.5 \
    --pull-off-n 1.90043e-3 --seed $((60 + k))
  run cohesion "h-4000-70-$I" 4000 70 2.51707e-4 -- --inertial-number "$I" --friction constant:0.5 \
    --pull-off-n 2.51707e-4 --seed $((70 + k))
  run cohesion "h-4000-300-$I" 4000 300 4.75106e-4 -- --inertial-number "$I" --friction constant:0.5 \
    --pull-off-n 4.75106e-4 --seed $((80 + k))
done

# Recordings: the uncoated curves belong to both sets.
if "$SWEEP" synth --help | grep -q -- --from-dem; then
  "$SWEEP" synth --from-dem "$OUT/dem-runs-uncoated.jsonl" --from-dem "$OUT/dem-runs-contact.jsonl" \
    --out data/recordings/dem-contact-distribution.csv >"$OUT/dem-convert.txt"
  "$SWEEP" synth --from-dem "$OUT/dem-runs-uncoated.jsonl" --from-dem "$OUT/dem-runs-cohesion.jsonl" \
    --out data/recordings/dem-cohesion.csv >>"$OUT/dem-convert.txt"
  # The diagnoses (seconds): against the mean-field (the claim under test) and, for the contact
  # set, against the extended mean-field of Appendix A for comparison.
  for set in contact-distribution cohesion; do
    "$SWEEP" diagnose --recordings "data/recordings/dem-$set.csv" --report "$OUT/dem-$set" \
      --json "$OUT/dem-$set.json" >"$OUT/dem-$set.txt"
  done
  "$SWEEP" diagnose --recordings data/recordings/dem-contact-distribution.csv --model meanfield_ext \
    --json "$OUT/dem-contact-distribution-ext.json" >"$OUT/dem-contact-distribution-ext.txt"
  # With the DEM grains' own closure (a snapshot of `sweep calibrate`'s table,
  # docs/diagnose/dem-closure-snapshot.csv): the base then calibrates only L*_inf, B, Delta_L.
  CLOSURE="${CLOSURE:-$OUT/dem-closure-snapshot.csv}"
  if [ -f "$CLOSURE" ]; then
    for set in contact-distribution cohesion; do
      "$SWEEP" diagnose --recordings "data/recordings/dem-$set.csv" --closure "$CLOSURE" \
        --json "$OUT/dem-$set-demclosure.json" >"$OUT/dem-$set-demclosure.txt"
    done
  fi
else
  echo "this sweep binary has no 'synth --from-dem'; convert and diagnose with a newer build" >&2
fi
