#!/usr/bin/env bash
# Identification of `sweep diagnose` on out-of-family synthetic data: campaigns whose hidden
# physics is written in forms that none of the candidate models has
# (crates/diagnose/src/outfamily.rs), for each design preset (paper_like, lab_like, small) x
# mechanism (none and five) x seed, each written to CSV, read back and diagnosed.
# Writes docs/diagnose/out-of-family.md (tables) and docs/diagnose/out-of-family.json (every
# campaign with its drawn parameters).
# Usage: scripts/diagnose/out_of_family.sh [SEEDS]   (default 6 seeds per design and mechanism)
# Cost: about 5-15 s of one core per campaign (18 campaigns per seed), run on all cores.
set -euo pipefail
cd "$(dirname "$0")/../.."
SEEDS="${1:-6}"
OUT_MD=docs/diagnose/out-of-family.md
OUT_JSON=docs/diagnose/out-of-family.json
mkdir -p docs/diagnose
TMP=$(mktemp)
trap 'rm -f "$TMP"' EXIT
cargo run --release -p sweep-diagnose --example out_of_family -- "$SEEDS" "$TMP" "$OUT_JSON"
{
  echo "# Identification on out-of-family data"
  echo
  echo "Made by \`scripts/diagnose/out_of_family.sh $SEEDS\` ($(date -u +%Y-%m-%d)). The recordings"
  echo "come from \`crates/diagnose/src/outfamily.rs\`: base physics and hidden mechanisms written in"
  echo "forms the candidates do not have (size-dependent L*inf, a closure of other shape, S2 or"
  echo "log-Student-t contact spreads, Rognon-like cohesion, gamma or bimodal coatings, rate-dependent"
  echo "slip, a different soft-grain law). A seed fixes the base material for every design and"
  echo "mechanism. Every campaign is in \`docs/diagnose/out-of-family.json\`."
  echo
  cat "$TMP"
} > "$OUT_MD"
echo "wrote $OUT_MD and $OUT_JSON"
