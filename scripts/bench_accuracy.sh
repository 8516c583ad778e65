#!/usr/bin/env bash
# Accuracy of mmslam on the simulator scenarios, mode by mode (the paper's Table II shape), side
# by side with the KISS-ICP baseline when its results exist; the issue-7 comparison of modes
# over seeds.
#   scripts/bench_accuracy.sh [SIM_DIR=data/sim] [scenario ...]
# A scenario is a folder SIM_DIR/<s>/ with <s>.mcap, rig.toml and gt.tum (scripts/simulate.py
# output); other seeds of a scenario are folders named <s>_seed<N> (simulate.py --name), and the
# summary averages every scenario over its seeds and counts, per scenario, which of the fused
# and the V+IMU mode has the lower mean ATE and end-to-end error.
# Environment:
#   MODES="fused vi hi v h"  modes to run (fused = all LiDARs + IMU, vi = --lidars velodyne, hi =
#                            --lidars livox, v / h = the same without the IMU); default
#                            "fused vi hi v"
#   MMSLAM_CONFIG=FILE       --config for every run (e.g. scripts/mmslam_window.toml)
#   EXTRA_ARGS="..."         more `mmslam run` arguments (e.g. --no-loops)
#   JOBS=N                   runs at a time (default 1); THREADS=N  --threads per run (default 2)
#   OUT=DIR                  results (default results/accuracy)
#   RUN_KISS=1               also run scripts/kiss_baseline.sh first (needs .venv-peers); without
#                            it, existing KISS-ICP results in SIM_DIR are used
# Generates nothing: run scripts/gen_scenarios.sh first. Writes
# OUT/<scenario>/<mode>/{trajectory.tum,run.json,eval.json,log.txt,time.txt} and prints the
# table (also OUT/table.md). Results do not depend on JOBS or THREADS; the CPU times in
# time.txt do depend on the load.
set -euo pipefail
cd "$(dirname "$0")/.."
SIM=${1:-data/sim}
shift || true
SCEN=${*:-office corridor hall street}
MODES=${MODES:-"fused vi hi v"}
OUT=${OUT:-results/accuracy}
JOBS=${JOBS:-1}
THREADS=${THREADS:-2}
if [ "${RUN_KISS:-0}" = 1 ]; then
  bash scripts/kiss_baseline.sh "$SIM" $SCEN
fi
cargo build --release -q -p mmslam-cli
BIN=$(cargo metadata --format-version 1 --no-deps | python3 -c 'import json,sys; print(json.load(sys.stdin)["target_directory"])')/release/mmslam
export BIN SIM OUT THREADS MMSLAM_CONFIG="${MMSLAM_CONFIG:-}" EXTRA_ARGS="${EXTRA_ARGS:-}"

# One run: scenario and mode as arguments.
one() {
  local s=$1 m=$2 d="$SIM/$1" args
  case $m in
    fused) args=() ;;
    vi) args=(--lidars velodyne) ;;
    hi) args=(--lidars livox) ;;
    v) args=(--lidars velodyne --no-imu) ;;
    h) args=(--lidars livox --no-imu) ;;
    *) echo "unknown mode $m" >&2; return 2 ;;
  esac
  local o="$OUT/$s/$m"
  rm -rf "$o"
  mkdir -p "$o"
  # shellcheck disable=SC2086  # EXTRA_ARGS is a list of words
  /usr/bin/time -f "%e %U %S %M" -o "$o/time.txt" "$BIN" run "$d/$s.mcap" --rig "$d/rig.toml" \
    --out "$o" --threads "$THREADS" "${args[@]}" ${MMSLAM_CONFIG:+--config "$MMSLAM_CONFIG"} \
    $EXTRA_ARGS > "$o/log.txt" 2>&1 || echo "run failed: $s $m (see $o/log.txt)" >&2
  "$BIN" eval --gt "$d/gt.tum" "$o/trajectory.tum" --json > "$o/eval.json" 2> "$o/eval.err" || true
  echo "done: $s $m" >&2
}
export -f one

for s in $SCEN; do
  [ -f "$SIM/$s/$s.mcap" ] || { echo "skip $s: $SIM/$s/$s.mcap missing" >&2; continue; }
  for m in $MODES; do echo "$s $m"; done
done | xargs -P "$JOBS" -L 1 bash -c 'one "$0" "$1"'
python3 scripts/summarize_accuracy.py "$OUT" "$SIM" $SCEN | tee "$OUT/table.md"
