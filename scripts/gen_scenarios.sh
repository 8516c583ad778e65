#!/usr/bin/env bash
# Generates the simulator scenarios and reports timings.
#   bash scripts/gen_scenarios.sh [OUT] [--ci] [--plots]
#     default OUT: data/sim (full scenarios: office, corridor, hall, street; ~7-9 min on 2 cores)
#     --ci       : OUT defaults to data/sim-ci; short/light variants <scen>_short used by the
#                  accuracy tests (static start + a fraction of the motion, 25 % points),
#                  tiny_voff (tiny scene, 23 ms velodyne clock offset, also /livox/points) and
#                  street_loop (the whole street block at 2x speed, 10 % points: it returns to
#                  its start, for tests/loops_sim.rs) (~2-3 min)
#     --plots    : also write docs/img/<scenario>.png (top views, full scenarios only)
# Needs the simulator venv (.venv, see scripts/requirements.txt) or PYTHON=...
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-.venv/bin/python}
OUT=""
CI=0
PLOTS=0
for a in "$@"; do
  case "$a" in
    --ci) CI=1 ;;
    --plots) PLOTS=1 ;;
    *) OUT="$a" ;;
  esac
done
THREADS=${MMSIM_THREADS:-2}
run() {  # name, args...
  local name=$1; shift
  local t0=$(date +%s.%N)
  $PY scripts/simulate.py --threads "$THREADS" "$@"
  local t1=$(date +%s.%N)
  awk -v n="$name" -v a="$t0" -v b="$t1" 'BEGIN{printf "TIMING %-14s %7.1f s\n", n, b-a}' | tee -a "$OUT/timings.txt"
}
if [ "$CI" = 1 ]; then
  OUT=${OUT:-data/sim-ci}
  mkdir -p "$OUT"; : > "$OUT/timings.txt"
  T0=$(date +%s)
  # keep in sync with SHORT in scripts/tests/conftest.py
  run office_short   --scenario office   --name office_short   --out "$OUT" --duration-scale 0.25 --points-scale 0.25
  run corridor_short --scenario corridor --name corridor_short --out "$OUT" --duration-scale 0.1  --points-scale 0.25
  run hall_short     --scenario hall     --name hall_short     --out "$OUT" --duration-scale 0.1  --points-scale 0.25
  run street_short   --scenario street   --name street_short   --out "$OUT" --duration-scale 0.2  --points-scale 0.25
  run tiny_voff      --scenario tiny     --name tiny_voff      --out "$OUT" --velodyne-clock-offset-s 0.023 \
      --points-scale 0.1 --formats ros1,ros2,mcap --livox-pointcloud2
  run street_loop    --scenario street   --name street_loop    --out "$OUT" --speed-scale 2 \
      --points-scale 0.1 --formats ros1
  echo "TIMING total $(( $(date +%s) - T0 )) s" | tee -a "$OUT/timings.txt"
else
  OUT=${OUT:-data/sim}
  mkdir -p "$OUT"; : > "$OUT/timings.txt"
  T0=$(date +%s)
  for s in office corridor hall street; do
    run "$s" --scenario "$s" --out "$OUT"
  done
  echo "TIMING total $(( $(date +%s) - T0 )) s" | tee -a "$OUT/timings.txt"
  if [ "$PLOTS" = 1 ]; then
    for s in office corridor hall street; do
      $PY scripts/plot_scenes.py "$OUT/$s" --out "docs/img/$s.png" --map-every 20 --dpi 80
    done
  fi
fi
du -sh "$OUT"/* | sed 's/^/SIZE /'
