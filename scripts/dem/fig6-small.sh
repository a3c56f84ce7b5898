#!/bin/sh
# The reduced Fig. 6 validation of issue 6 item 5 (docs/dem.md, "Coated law: Fig. 6 trends,
# DEM vs mean-field, contact statistics"). About 20 CPU-minutes of DEM on one core.
#   scripts/dem/fig6-small.sh [RESULTS_DIR]
# 1. the coated-law DEM and both mean-field models on the same points (two grids, one results
#    directory), then the atlas;
# 2. extra coated points with `sweep dem-point`: a second packing seed at P/P* = 1e-5, b = 3.5,
#    and I = 0.01 at P/P* = 1e-3 -> docs/dem/fig6-small.extra.jsonl;
# 3. the constant-mu_p contact statistics (every definition of x = V d^2 sqrt(rho P)/F_n, raw
#    histograms) -> docs/dem/fig6-small.contacts.jsonl. mu_p = 0.5 at I = 0.3 uses seed 2: seed 1
#    stops at step 468 on a runaway overlap (see docs/dem.md);
# 4. the committed table and figures (needs pyarrow, pandas, matplotlib, pillow:
#    tests/python/requirements.txt; PYTHON selects the interpreter).
# The LAMMPS cross-check of the contact statistics is scripts/lammps/in.shear_stats.
set -eu
RES=${1:-results/fig6-small}
SWEEP=${SWEEP:-sweep}
PYTHON=${PYTHON:-python3}
CARGO_TARGET_DIR=${CARGO_TARGET_DIR:-target}
nice -n 19 "$SWEEP" submit sweeps/fig6-small.yaml --workers 1 --no-progress --out "$RES"
nice -n 19 "$SWEEP" submit sweeps/fig6-small-coating.yaml --workers 1 --no-progress --out "$RES"
"$SWEEP" atlas "$RES"

EXTRA=docs/dem/fig6-small.extra.jsonl
: >"$EXTRA"
point() { # P/P* I SEED
  cmd="sweep dem-point --pressure-pa 1000 --inertial-number $2 --friction coated --p-over-pstar $1 --b-tilde 3.5 --delta-l 0.9 --seed $3 --threads 1 --min-strain 1 --window-strain 1.5 --strain-budget 4"
  line=$(nice -n 19 "$SWEEP" ${cmd#sweep })
  printf '{"command":"%s","result":%s}\n' "$cmd" "$line" >>"$EXTRA"
}
for i in 0.3 0.1 0.03; do point 1e-5 "$i" 2; done
point 1e-3 0.01 1

cargo build --release -p sweep-dem --example contact_stats
CS="$CARGO_TARGET_DIR/release/examples/contact_stats"
OUT=docs/dem/fig6-small.contacts.jsonl
# MU_P MIN_STRAIN WINDOW BUDGET I...: the grids' strain settings; the first line is the bins.
nice -n 19 "$CS" 0.5 1 1.5 4 0.1 0.03 >"$OUT"
SEED=2 nice -n 19 "$CS" 0.5 1 1.5 4 0.3 | tail -n +2 >>"$OUT"
nice -n 19 "$CS" 0.05 1 1.5 4 0.3 0.1 0.03 | tail -n +2 >>"$OUT"

"$PYTHON" scripts/dem/fig6_small.py "$RES" "$OUT" "$SWEEP" "$EXTRA" >docs/dem/fig6-small.tables.md
# The atlas figures, DEM | mean-field | extended mean-field side by side.
"$PYTHON" - "$RES/atlas/figures" <<'PY'
import sys
from PIL import Image
f = sys.argv[1]
for fam, name in [("vary-P_b3.5_dL0.9", "vary-P"), ("vary-b_P1e-5_dL0.9", "vary-b")]:
    ims = [Image.open(f"{f}/{m}_{fam}.png").convert("RGB") for m in ("dem", "meanfield", "meanfield_ext")]
    out = Image.new("RGB", (sum(i.width for i in ims), max(i.height for i in ims)), "white")
    x = 0
    for i in ims:
        out.paste(i, (x, 0))
        x += i.width
    out.save(f"docs/figures/fig6-dem-atlas-{name}.png", optimize=True)
PY
