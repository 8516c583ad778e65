#!/usr/bin/env bash
# Accuracy and speed of mmslam on the simulator scenarios, mode by mode (the paper's Table II
# shape), side by side with the KISS-ICP baseline when its results exist.
#   scripts/bench_accuracy.sh [SIM_DIR=data/sim] [scenario ...]
# Generates nothing: run scripts/gen_scenarios.sh first. With RUN_KISS=1 it also runs
# scripts/kiss_baseline.sh (KISS-ICP on the VLP-16 topic; needs .venv-peers, see that script) so
# the table has the KISS-ICP rows of the same data; without it, existing KISS results are used. Writes results/accuracy/<scenario>/<mode>/{trajectory.tum,run.json,eval.json}
# and prints a markdown table (also saved as results/accuracy/table.md).
# Modes: fused (all LiDARs + IMU), V+I, H+I, V (no IMU); extra modes via MODES="...".
set -euo pipefail
cd "$(dirname "$0")/.."
SIM=${1:-data/sim}
shift || true
SCEN=${*:-office corridor hall street}
MODES=${MODES:-"fused vi hi v"}
OUT=${OUT:-results/accuracy}
if [ "${RUN_KISS:-0}" = 1 ]; then
  bash scripts/kiss_baseline.sh "$SIM" $SCEN
fi
cargo build --release -q -p mmslam-cli
BIN=$(cargo metadata --format-version 1 --no-deps | python3 -c 'import json,sys; print(json.load(sys.stdin)["target_directory"])')/release/mmslam
for s in $SCEN; do
  d="$SIM/$s"
  [ -d "$d" ] || { echo "skip $s: $d missing" >&2; continue; }
  bag="$d/$s.mcap"
  for m in $MODES; do
    case $m in
      fused) args=() ;;
      vi) args=(--lidars velodyne) ;;
      hi) args=(--lidars livox) ;;
      v) args=(--lidars velodyne --no-imu) ;;
      h) args=(--lidars livox --no-imu) ;;
      *) echo "unknown mode $m" >&2; exit 2 ;;
    esac
    o="$OUT/$s/$m"
    mkdir -p "$o"
    /usr/bin/time -f "%e %M" -o "$o/time.txt" "$BIN" run "$bag" --rig "$d/rig.toml" --out "$o" "${args[@]}" \
      ${MMSLAM_CONFIG:+--config "$MMSLAM_CONFIG"} > "$o/log.txt" 2>&1 || echo "run failed: $s $m (see $o/log.txt)" >&2
    "$BIN" eval --gt "$d/gt.tum" "$o/trajectory.tum" --json > "$o/eval.json" 2> "$o/eval.err" || true
  done
done
python3 scripts/summarize_accuracy.py "$OUT" "$SIM" $SCEN | tee "$OUT/table.md"
