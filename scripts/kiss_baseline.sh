#!/usr/bin/env bash
# KISS-ICP 1.3.0 baseline on the VLP-16 topic of each generated scenario.
#   bash scripts/kiss_baseline.sh [SIM_DIR=data/sim] [scenario ...]
# Needs .venv-peers (see docs/benchmarks.md):
#   apt-get install -y libusb-1.0-0 libgl1 libgomp1
#   python3 -m venv .venv-peers && .venv-peers/bin/pip install "kiss-icp==1.3.0" "evo==1.38.1" \
#       "rosbags>=0.11.1,<0.12,!=0.11.6"
# KISS_CONFIG=default (default) or indoor: scripts/peers/kiss_<config>.yaml (also used by
#   scripts/bench.py): KISS-ICP's defaults with 2 threads, or the 0.3 m-voxel room config.
# Per scenario it prints the evo APE (SE(3)-aligned) and the unaligned end-to-start drift, and
# appends a row to SIM_DIR/kiss_results_<config>.md.
set -euo pipefail
cd "$(dirname "$0")/.."
SIM=${1:-data/sim}
shift || true
SCEN=${*:-office corridor hall street}
VP=.venv-peers/bin
CONF=${KISS_CONFIG:-default}
OUTROOT=${KISS_OUT:-results/kiss}/$CONF
mkdir -p "$OUTROOT"
CFG=scripts/peers/kiss_$CONF.yaml
[ -f "$CFG" ] || { echo "unknown KISS_CONFIG $CONF (no $CFG)" >&2; exit 2; }
RES="$SIM/kiss_results_$CONF.md"
echo "| scenario | frames | ATE RMSE [m] | ATE mean [m] | ATE max [m] | end drift [m] | end drift [deg] | wall [s] |" > "$RES"
echo "|---|---|---|---|---|---|---|---|" >> "$RES"
for s in $SCEN; do
  d="$SIM/$s"
  t0=$(date +%s)
  COLUMNS=120 kiss_icp_out_dir="$OUTROOT/runs" $VP/kiss_icp_pipeline --config "$CFG" --topic /velodyne_points "$d/$s.bag" > "$OUTROOT/$s.log" 2>&1
  t1=$(date +%s)
  run=$(readlink -f "$OUTROOT/runs/latest")
  PYTHONPATH= $VP/python scripts/kiss_eval.py "$run" "$d" "$OUTROOT/${s}_est.tum" | tee "$OUTROOT/${s}_drift.txt"
  rm -f "$OUTROOT/${s}_ape.zip"
  $VP/evo_ape tum "$d/gt_velodyne_sweeps.tum" "$OUTROOT/${s}_est.tum" -a --save_results "$OUTROOT/${s}_ape.zip" \
      --no_warnings > "$OUTROOT/${s}_ape.txt"
  cat "$OUTROOT/${s}_ape.txt"
  stats=$(unzip -p "$OUTROOT/${s}_ape.zip" stats.json)
  n=$(grep -vc '^#' "$d/gt_velodyne_sweeps.tum")
  row=$(PYTHONPATH= $VP/python - "$stats" "$OUTROOT/${s}_drift.txt" <<'PY'
import json, sys
s = json.loads(sys.argv[1]); d = open(sys.argv[2]).read().split()
print(f"{s['rmse']:.3f} | {s['mean']:.3f} | {s['max']:.3f} | {float(d[1]):.3f} | {float(d[3]):.2f}")
PY
)
  echo "| $s | $n | $row | $((t1 - t0)) |" | tee -a "$RES"
done
