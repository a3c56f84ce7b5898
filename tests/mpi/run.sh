#!/usr/bin/env bash
# ok() always succeeds, so `A && ok || bad` is an if-then-else here.
# shellcheck disable=SC2015
# MPI tests (issue 7), run from anywhere: bash tests/mpi/run.sh
#
# Needs openmpi-bin, libopenmpi-dev and libclang-dev. Builds `sweep` with the `mpi` feature,
# then checks that:
#   1. the same mean-field grid through `mpirun -n 2 sweep mpi` and through the embedded gRPC
#      `sweep submit` gives the same point ids with bit-identical values;
#   2. a rerun resumes: nothing when complete, exactly the missing points after a part file is
#      removed;
#   3. a grid with an error is refused on every rank without hanging;
#   4. a rank that panics on a point (SWEEP_MPI_FAIL_AT_POINT) aborts the whole job within a
#      timeout, with a message naming the rank and the point; the part files already written
#      stay readable and a rerun completes the grid;
#   5. a small DEM grid runs under `mpirun -n 2` when this build has the DEM model;
#   6. SIGUSR1 drains a running job (exit 75, published results kept) and a rerun resumes.
# Prints "N passed, M failed" and exits non-zero on any failure.
set -euo pipefail

ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)
cd "$ROOT"
export CARGO_TARGET_DIR=${CARGO_TARGET_DIR:-$ROOT/target}
# OpenMPI refuses to run as root without these (CI runs as root).
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
# Keep OpenMPI on shared memory and loopback: no network probing on CI machines.
export OMPI_MCA_btl=self,vader,tcp OMPI_MCA_btl_tcp_if_include=lo OMPI_MCA_oob_tcp_if_include=lo
TIMEOUT=${SWEEP_MPI_TIMEOUT:-120}

echo "== building sweep with --features mpi"
cargo build -q -p sweep-cli --features mpi
cargo build -q -p sweep-mpi --example compare_results
SWEEP="$CARGO_TARGET_DIR/debug/sweep"
COMPARE="$CARGO_TARGET_DIR/debug/examples/compare_results"

WORK=$(mktemp -d)
trap 'rm -rf "$WORK"' EXIT
PASS=0
FAIL=0
ok() { echo "ok   $1"; PASS=$((PASS + 1)); }
bad() { echo "FAIL $1"; FAIL=$((FAIL + 1)); }
mpi() { local n=$1; shift; timeout "$TIMEOUT" mpirun --oversubscribe -n "$n" "$SWEEP" mpi "$@"; }
nparts() { { find "$1" -maxdepth 1 -name '*.parquet' 2>/dev/null || true; } | wc -l; }

cat >"$WORK/grid.yaml" <<'YAML'
name: mpi-vs-grpc
models: [meanfield, meanfield_ext]
grid:
  P_over_Pstar: {logspace: [-7, -3, 5]}
  b_tilde: [1.0, 5.0]
  delta_L: [0.5, 0.9]
  I: {logspace: [-4, 0, 25]}
physics: {mu_dry: 0.5, mu_lub_inf: 0.05}
YAML
TOTAL=1000

echo "== 1. mpirun -n 2 sweep mpi vs sweep submit (embedded gRPC)"
if mpi 2 "$WORK/grid.yaml" --out "$WORK/mpi" --flush-rows 300 2>"$WORK/mpi.err"; then
    ok "mpirun -n 2 sweep mpi exits 0"
else
    bad "mpirun -n 2 sweep mpi failed: $(cat "$WORK/mpi.err")"
fi
grep -q "$TOTAL points, 0 already done, $TOTAL computed on 2 rank" "$WORK/mpi.err" \
    && ok "rank 0 reports $TOTAL computed on 2 ranks" || bad "summary: $(tail -n 3 "$WORK/mpi.err")"
if timeout "$TIMEOUT" "$SWEEP" submit "$WORK/grid.yaml" --out "$WORK/grpc" --workers 2 --no-progress 2>"$WORK/grpc.err"; then
    ok "sweep submit exits 0"
else
    bad "sweep submit failed: $(tail -n 5 "$WORK/grpc.err")"
fi
"$COMPARE" "$WORK/mpi" "$WORK/grpc" && ok "same ids, bit-identical values (MPI vs gRPC)" || bad "MPI and gRPC results differ"

echo "== 2. resume"
before=$(nparts "$WORK/mpi")
mpi 2 "$WORK/grid.yaml" --out "$WORK/mpi" 2>"$WORK/resume.err" || true
grep -q "$TOTAL already done, 0 computed" "$WORK/resume.err" && [[ $(nparts "$WORK/mpi") == "$before" ]] \
    && ok "a complete grid computes nothing and writes nothing" || bad "rerun: $(tail -n 2 "$WORK/resume.err")"
victim=$(find "$WORK/mpi" -maxdepth 1 -name '*.parquet' | sort | head -n 1)
rm -f "$victim"
mpi 3 "$WORK/grid.yaml" --out "$WORK/mpi" 2>"$WORK/resume2.err" || true
summary=$(grep -Eo "[0-9]+ already done, [0-9]+ computed on 3 rank" "$WORK/resume2.err" || true)
read -r done_ _ _ computed_ _ <<<"$summary"
if [[ -n "$summary" ]] && (( done_ > 0 && computed_ > 0 && done_ + computed_ == TOTAL )); then
    ok "after removing one part file, only its $computed_ points are recomputed ($done_ kept)"
else
    bad "partial resume: $(tail -n 2 "$WORK/resume2.err")"
fi
"$COMPARE" "$WORK/mpi" "$WORK/grpc" >/dev/null && ok "resumed results identical to gRPC" || bad "resumed results differ"

echo "== 3. a bad grid is refused on every rank"
sed 's/^  I: /  I_typo: /' "$WORK/grid.yaml" >"$WORK/bad.yaml"
start=$SECONDS
if mpi 2 "$WORK/bad.yaml" --out "$WORK/bad" 2>"$WORK/bad.err"; then
    bad "a bad grid was accepted"
else
    grep -q "I_typo" "$WORK/bad.err" && ok "bad grid refused naming the key, in $((SECONDS - start)) s" \
        || bad "bad grid message: $(cat "$WORK/bad.err")"
fi

echo "== 4. a failing rank aborts the job"
K=437
ID=$("$COMPARE" --id-of "$K" "$WORK/grid.yaml")
start=$SECONDS
set +e
SWEEP_MPI_FAIL_AT_POINT=$K mpi 3 "$WORK/grid.yaml" --out "$WORK/fail" --batch 10 --flush-rows 50 2>"$WORK/fail.err"
code=$?
set -e
took=$((SECONDS - start))
if [[ $code -ne 0 && $code -ne 124 ]]; then
    ok "the job exits non-zero ($code) in ${took} s"
else
    bad "failing rank: exit $code after ${took} s (124 = hung until the timeout)"
fi
grep -Eq "rank [12] panicked on point $ID \(grid index $K\)" "$WORK/fail.err" \
    && ok "the message names the rank and the point" || bad "abort message: $(head -n 5 "$WORK/fail.err")"
written=$(nparts "$WORK/fail")
if (( written >= 1 )); then
    ok "$written part files were published before the abort"
else
    bad "no part file published before the abort"
fi
mpi 2 "$WORK/grid.yaml" --out "$WORK/fail" 2>"$WORK/fail2.err" && grep -q "computed" "$WORK/fail2.err" \
    && ok "the rerun completes" || bad "rerun after abort: $(tail -n 3 "$WORK/fail2.err")"
"$COMPARE" "$WORK/fail" "$WORK/grpc" >/dev/null && ok "after abort + rerun: identical to gRPC, no point twice" \
    || bad "after abort + rerun the results differ"

echo "== 5. a small DEM grid under mpirun -n 2"
cat >"$WORK/dem.yaml" <<'YAML'
name: mpi-dem
models: [dem]
grid:
  P_over_Pstar: [1.0e-4]
  b_tilde: [5.0]
  delta_L: [0.9]
  I: [0.1, 0.3]
dem: {cell_x_d: 4, cell_y_d: 4, height_d: 2, min_strain: 0.0, window_strain: 0.1, strain_budget: 0.1, friction: {constant: 0.5}}
YAML
if mpi 2 "$WORK/dem.yaml" --out "$WORK/dem" 2>"$WORK/dem.err"; then
    grep -q "2 points, 0 already done, 2 computed on 2 rank" "$WORK/dem.err" \
        && ok "DEM grid: 2 points under mpirun -n 2" || bad "DEM summary: $(tail -n 2 "$WORK/dem.err")"
    statuses=$("$COMPARE" --statuses "$WORK/dem")
    # Each DEM row carries its measurement (steps is DEM-only) and none failed.
    [[ "$statuses" != *failed=* && "$statuses" == *"steps=2"* ]] \
        && ok "DEM rows measured, not failed ($statuses)" || bad "DEM rows: $statuses"
elif grep -q "unavailable" "$WORK/dem.err"; then
    echo "skip DEM grid: this build has no DEM model ($(grep -m1 unavailable "$WORK/dem.err"))"
else
    bad "DEM grid under MPI: $(tail -n 5 "$WORK/dem.err")"
fi

echo "== 6. SIGUSR1 drains: rank 0 publishes what is out and exits 75; a rerun resumes"
sed 's/^name: .*/name: mpi-drain/; s/^  I: .*/  I: {logspace: [-4, 0, 200]}/; s/^  P_over_Pstar: .*/  P_over_Pstar: {logspace: [-7, -3, 40]}/' \
    "$WORK/grid.yaml" >"$WORK/drain.yaml"
DRAIN_TOTAL=64000
mpirun --oversubscribe -n 3 "$SWEEP" mpi "$WORK/drain.yaml" --out "$WORK/drain" --batch 500 --flush-rows 2000 \
    2>"$WORK/drain.err" &
MPIRUN_PID=$!
for _ in $(seq 1 300); do
    if (( $(nparts "$WORK/drain") > 0 )) || ! kill -0 "$MPIRUN_PID" 2>/dev/null; then break; fi
    sleep 0.1
done
# mpirun forwards SIGUSR1 to every rank (under SLURM, the pilot forwards SIGTERM through srun).
kill -USR1 "$MPIRUN_PID" 2>/dev/null || true
for _ in $(seq 1 "$TIMEOUT"); do kill -0 "$MPIRUN_PID" 2>/dev/null || break; sleep 1; done
kill -KILL "$MPIRUN_PID" 2>/dev/null || true
set +e
wait "$MPIRUN_PID"
code=$?
set -e
left=$(grep -Eo "stopped early \(drain signal\): [0-9]+ points left" "$WORK/drain.err" | grep -Eo "[0-9]+ points" | grep -Eo "[0-9]+" || true)
if [[ $code -eq 75 && -n "$left" ]] && (( left > 0 && left < DRAIN_TOTAL )); then
    ok "drained with exit 75, $left of $DRAIN_TOTAL points left"
else
    bad "drain: exit $code, $(tail -n 3 "$WORK/drain.err")"
fi
if mpi 3 "$WORK/drain.yaml" --out "$WORK/drain" 2>"$WORK/drain2.err" \
    && grep -q "$DRAIN_TOTAL points, $((DRAIN_TOTAL - left)) already done, $left computed" "$WORK/drain2.err"; then
    ok "the rerun computes exactly the $left points left"
else
    bad "rerun after drain: $(tail -n 3 "$WORK/drain2.err")"
fi

echo "== 7. the SLURM pilot in mpi mode (stand-ins for srun and scontrol)"
mkdir -p "$WORK/bin"
cat >"$WORK/bin/srun" <<'SH'
#!/usr/bin/env bash
# Stand-in for `srun --mpi=pmix CMD`: mpirun with 2 ranks; srun's SIGTERM forwarding becomes
# SIGUSR1, which mpirun forwards to the ranks.
while [[ "${1:-}" == --* ]]; do shift; done
mpirun --oversubscribe -n 2 "$@" &
pid=$!
trap 'kill -USR1 "$pid" 2>/dev/null' TERM INT USR1
while kill -0 "$pid" 2>/dev/null; do wait "$pid" || true; done
wait "$pid"
SH
cat >"$WORK/bin/scontrol" <<'SH'
#!/usr/bin/env bash
case "$1 ${2:-}" in
    "show hostnames") echo localhost ;;
    requeue*) echo "$2" >>"$FAKE_SLURM_DIR/requeued" ;;
    *) exit 1 ;;
esac
SH
chmod +x "$WORK/bin/srun" "$WORK/bin/scontrol"
printf 'nodes: 1\nntasks_per_node: 2\ntime: "00:10:00"\nsignal_seconds: 60\nmode: mpi\nbinary: %s\n' "$SWEEP" \
    >"$WORK/mpi.profile.yaml"
if "$SWEEP" submit "$WORK/grid.yaml" --slurm "$WORK/mpi.profile.yaml" --dry-run --out "$WORK/pilot" >"$WORK/pilot.sbatch"; then
    if (cd "$WORK" && PATH="$WORK/bin:$PATH" SLURM_JOB_ID=77 SLURM_JOB_NODELIST=localhost SLURM_JOB_NUM_NODES=1 \
        FAKE_SLURM_DIR="$WORK" timeout "$TIMEOUT" bash "$WORK/pilot.sbatch" >"$WORK/pilot.out" 2>&1); then
        ok "the rendered mpi-mode pilot runs to completion"
    else
        bad "mpi-mode pilot: $(tail -n 5 "$WORK/pilot.out")"
    fi
    "$COMPARE" "$WORK/pilot" "$WORK/grpc" >/dev/null && [[ ! -e "$WORK/requeued" ]] \
        && ok "mpi-mode pilot results identical to gRPC, no requeue" || bad "mpi-mode pilot results differ"
else
    bad "rendering the mpi-mode pilot"
fi

echo "== 8. one DEM point across 2 ranks: the trajectory of 2 threads, bit for bit"
# 9d x 9d x 3d cell (two slabs of 4.5d), short strain: the JSON fields that do not measure time
# must be identical (floats printed with all their digits).
DEMARGS=(dem-point --cell-d 9 --height-d 3 --strain-budget 0.6 --min-strain 0.2 --window-strain 0.3)
strip_timing() { python3 -c 'import json,sys; d=json.loads(sys.stdin.read()); [d.pop(k, None) for k in ("shear_seconds","seconds_per_strain","threads","ranks")]; print(json.dumps(d, sort_keys=True))'; }
if timeout "$TIMEOUT" mpirun -n 2 "$SWEEP" "${DEMARGS[@]}" >"$WORK/dem-ranks.json" 2>"$WORK/dem-ranks.err" \
    && "$SWEEP" "${DEMARGS[@]}" --threads 2 >"$WORK/dem-threads.json" 2>"$WORK/dem-threads.err"; then
    [[ $(wc -l <"$WORK/dem-ranks.json") -eq 1 ]] && grep -q '"ranks":2' "$WORK/dem-ranks.json" \
        && ok "mpirun -n 2 sweep dem-point prints one line, from rank 0" || bad "dem-point output: $(cat "$WORK/dem-ranks.json")"
    [[ "$(strip_timing <"$WORK/dem-ranks.json")" == "$(strip_timing <"$WORK/dem-threads.json")" ]] \
        && ok "2 ranks and 2 threads give the same mu, phi, steps, contact fit (bitwise)" \
        || bad "ranks vs threads differ: $(strip_timing <"$WORK/dem-ranks.json") vs $(strip_timing <"$WORK/dem-threads.json")"
else
    bad "dem-point across ranks: $(tail -n 5 "$WORK/dem-ranks.err" "$WORK/dem-threads.err")"
fi
# 3 ranks on a 9d box: slabs of 3d are narrower than two neighbour cells -> a clear refusal.
if timeout "$TIMEOUT" mpirun --oversubscribe -n 3 "$SWEEP" dem-point --cell-d 5 --height-d 3 --strain-budget 0.1 >"$WORK/dem3.out" 2>&1; then
    bad "3 ranks on a 5d box should be refused"
else
    grep -q "use at most" "$WORK/dem3.out" && ok "too many ranks for the box: refused with the limit" \
        || bad "too many ranks: $(tail -n 3 "$WORK/dem3.out")"
fi

echo "mpi: $PASS passed, $FAIL failed"
(( FAIL == 0 ))
