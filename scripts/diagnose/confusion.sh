#!/usr/bin/env bash
# Full identification matrix of `sweep diagnose` on concealed synthetic data.
# Writes docs/diagnose-confusion.md (tables) and docs/diagnose-confusion.json (every trial).
# Usage: scripts/diagnose/confusion.sh [SEEDS]   (default 20 seeds per mechanism and strength)
set -euo pipefail
cd "$(dirname "$0")/../.."
SEEDS="${1:-20}"
OUT_MD=docs/diagnose-confusion.md
OUT_JSON=docs/diagnose-confusion.json
TMP=$(mktemp)
cargo run --release -p sweep-diagnose --example confusion -- "$SEEDS" "$TMP" "$OUT_JSON"
{
  echo "# Identification on concealed data: full matrix"
  echo
  echo "Made by \`scripts/diagnose/confusion.sh $SEEDS\` ($(date -u +%Y-%m-%d)): $SEEDS seeds per mechanism and"
  echo "strength, nulls as many as the mechanism trials of one strength; profile-likelihood intervals."
  echo "Strengths: see docs/diagnose.md. Every trial is in \`docs/diagnose-confusion.json\`."
  echo
  cat "$TMP"
} > "$OUT_MD"
rm -f "$TMP"
echo "wrote $OUT_MD and $OUT_JSON"
