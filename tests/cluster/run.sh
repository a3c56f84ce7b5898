#!/usr/bin/env bash
# Cluster deployment tests (issue 9), run from anywhere: bash tests/cluster/run.sh
#
#   1. shellcheck on every shell script of deploy/ and tests/, and on the sbatch files that
#      `sweep submit --slurm PROFILE --dry-run` renders for the built-in profile and every
#      shipped profile (workers and MPI modes);
#   2. the Kubernetes manifests against the Kubernetes API schemas (kubernetes-validate from
#      PyPI, strict: unknown fields are errors) and tests/cluster/check_manifests.py for the
#      fields the pieces need to find each other (also the compose file and the Dockerfile);
#      the example grid of the ConfigMap is validated by `sweep` itself;
#   3. the local cluster of separate processes with faults (SIGKILL, SIGSTOP past the lease,
#      coordinator restart): cargo test -p sweep-cli --test cluster_faults.
# Needs shellcheck (apt-get install shellcheck) and python3 with venv. Prints
# "N passed, M failed" and exits non-zero on any failure.
set -euo pipefail

ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)
cd "$ROOT"
export CARGO_TARGET_DIR=${CARGO_TARGET_DIR:-$ROOT/target}
WORK=$(mktemp -d)
trap 'rm -rf "$WORK"' EXIT
PASS=0
FAIL=0
ok() { echo "ok   $1"; PASS=$((PASS + 1)); }
bad() { echo "FAIL $1"; FAIL=$((FAIL + 1)); }

echo "== building sweep"
cargo build -q -p sweep-cli
SWEEP="$CARGO_TARGET_DIR/debug/sweep"

echo "== 1. shellcheck"
mapfile -t scripts < <(find deploy tests -name '*.sh' -type f | sort)
for s in "${scripts[@]}"; do
    if shellcheck "$s"; then ok "shellcheck $s"; else bad "shellcheck $s"; fi
done
profiles=(default)
while IFS= read -r p; do profiles+=("$p"); done < <(find deploy/slurm -name '*.profile.*' -type f | sort)
for p in "${profiles[@]}"; do
    name=$(basename "$p")
    if "$SWEEP" submit sweeps/quickstart.yaml --slurm "$p" --dry-run >"$WORK/$name.sbatch" 2>"$WORK/$name.err"; then
        if shellcheck "$WORK/$name.sbatch"; then ok "rendered sbatch ($name) passes shellcheck"; else bad "rendered sbatch ($name) fails shellcheck"; fi
        if grep -q '^#SBATCH --signal=B:USR1@' "$WORK/$name.sbatch" && grep -q '^#SBATCH --requeue' "$WORK/$name.sbatch"; then
            ok "rendered sbatch ($name) asks for the walltime signal and requeue"
        else
            bad "rendered sbatch ($name) lacks --signal or --requeue"
        fi
    else
        bad "sweep submit --slurm $p --dry-run: $(cat "$WORK/$name.err")"
    fi
done
if "$SWEEP" submit sweeps/quickstart.yaml --slurm "$WORK/missing.yaml" --dry-run 2>"$WORK/missing.err"; then
    bad "a missing profile file was accepted"
else
    if grep -q "missing.yaml" "$WORK/missing.err"; then
        ok "a missing profile is refused, naming the file"
    else
        bad "missing profile: $(cat "$WORK/missing.err")"
    fi
fi

echo "== 2. manifests"
PY=python3
if ! python3 -c 'import yaml' 2>/dev/null || ! command -v kubernetes-validate >/dev/null; then
    python3 -m venv "$WORK/venv"
    "$WORK/venv/bin/pip" install -q pyyaml kubernetes-validate
    PY="$WORK/venv/bin/python"
    export PATH="$WORK/venv/bin:$PATH"
fi
mapfile -t manifests < <(find deploy/k8s -name '*.yaml' ! -name kustomization.yaml | sort)
if kubernetes-validate --strict --quiet "${manifests[@]}"; then
    ok "Kubernetes manifests validate against the API schemas (strict): ${manifests[*]}"
else
    bad "Kubernetes manifests fail schema validation"
fi
if "$PY" tests/cluster/check_manifests.py "$ROOT"; then ok "manifest cross-checks"; else bad "manifest cross-checks"; fi
"$PY" -c 'import sys, yaml; print(yaml.safe_load(open(sys.argv[1]))["data"]["grid.yaml"], end="")' \
    deploy/k8s/grid-configmap.yaml >"$WORK/k8s-grid.yaml"
if "$SWEEP" submit "$WORK/k8s-grid.yaml" --slurm default --dry-run >/dev/null 2>"$WORK/k8s-grid.err"; then
    ok "the ConfigMap's grid is a valid grid for sweep"
else
    bad "the ConfigMap's grid: $(cat "$WORK/k8s-grid.err")"
fi

echo "== 3. local cluster with faults"
if cargo test -q -p sweep-cli --test cluster_faults; then ok "cluster_faults"; else bad "cluster_faults"; fi

echo "cluster: $PASS passed, $FAIL failed"
(( FAIL == 0 ))
