#!/usr/bin/env bash
# Issue 7 side-by-side: window vs scan_to_map mode on simulator scenarios.
#   bash scripts/bench_window.sh DATA_DIR [OUT_DIR]
# DATA_DIR holds <scenario>/<scenario>.mcap, rig.toml, gt.tum (scripts/simulate.py output).
# Prints one row per scenario and mode: ATE RMSE (SE(3)-aligned), end-to-end drift, ms/sweep,
# degenerate sweeps (end-to-end is meaningful only for scenarios that return to the start).
set -euo pipefail
DATA=${1:?data dir}
OUT=${2:-/tmp/bench_window}
BIN=${MMSLAM:-/work/target-window/release/mmslam}
mkdir -p "$OUT"
printf "%-16s %-12s %8s %8s %8s %6s\n" scenario mode ate_cm e2e_cm ms/sweep degen
for d in "$DATA"/*/; do
  s=$(basename "$d")
  bag=$(ls "$d"/*.mcap 2>/dev/null | head -1) || continue
  [ -n "$bag" ] || continue
  for mode in window scan_to_map; do
    o="$OUT/$s/$mode"; mkdir -p "$o"
    printf '[odometry]\nmode = "%s"\n' "$mode" > "$o/cfg.toml"
    "$BIN" run "$bag" --rig "$d/rig.toml" --config "$o/cfg.toml" --out "$o" --threads 2 >/dev/null 2>"$o/stderr" || { echo "$s $mode FAILED"; continue; }
    "$BIN" eval --gt "$d/gt.tum" "$o/trajectory.tum" --json > "$o/eval.json" 2>/dev/null || true
    python3 - "$o" "$s" "$mode" <<'PY'
import json,sys
o,s,mode=sys.argv[1:]
e=json.load(open(o+"/eval.json"))["results"][0]; r=json.load(open(o+"/run.json"))
fr=r["frames"]; st=r.get("timings",{}).get("stages_s",{})
tot=sum(v for k,v in st.items() if k not in ("decode_s","output_s"))
deg=sum(1 for f in fr if f.get("degenerate"))
print(f"{s:16s} {mode:12s} {100*e['ape.trans.rmse']:8.2f} {100*e['end_to_end.m']:8.2f} {1000*tot/max(1,len(fr)):8.2f} {deg:6d}")
PY
  done
done
