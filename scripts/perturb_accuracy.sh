#!/usr/bin/env bash
# Accuracy of a change beyond one run's luck: each scenario run with `[merge] plane_leaf_m`
# nudged to a few values around its default (0.4 m), so that rounding-level differences between
# two builds or configurations are averaged over instead of read from a single run. One line
# per run: scenario, leaf, wall (pipeline) [s], busy CPU of the stages [s], accepted loops,
# ATE RMSE [cm], end-to-end error [cm], process CPU (user + sys) [s]; then the mean ATE per
# scenario.
#   scripts/perturb_accuracy.sh BIN CONFIG|- "LEAVES" SCENARIO...
#   e.g. scripts/perturb_accuracy.sh target/release-lto/mmslam - "0.398 0.399 0.401 0.402" \
#          office office2 corridor corridor2 hall
# CONFIG is a TOML file merged under the leaf (or - for the defaults). Scenarios are folders of
# SIM (default data/sim) with <s>.bag or <s>.mcap, rig.toml and gt.tum.
set -euo pipefail
cd "$(dirname "$0")/.."
. scripts/scenario_bag.sh
bin=$1; variant=$2; leaves=$3; shift 3
sim=${SIM:-data/sim}
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
for s in "$@"; do
  d=$sim/$s
  bag=$(scenario_bag "$d" "$s") || exit 2
  sum=0; n=0
  for leaf in $leaves; do
    cfg=$tmp/cfg.toml; : > "$cfg"
    [ "$variant" != "-" ] && cat "$variant" > "$cfg"
    printf '\n[merge]\nplane_leaf_m = %s\n' "$leaf" >> "$cfg"
    out=$tmp/out; rm -rf "$out"
    if ! /usr/bin/time -f "%U %S" -o "$tmp/time" "$bin" run "$bag" --rig "$d/rig.toml" \
        --config "$cfg" --out "$out" > /dev/null 2> "$tmp/log"; then
      echo "$s $leaf FAILED: $(tail -1 "$tmp/log")"; continue
    fi
    cpu=$(awk '{print $1 + $2}' "$tmp/time")
    w=$(python3 -c "import json,sys; r=json.load(open(sys.argv[1])); t=r['timings']
print(round(t['wall_s'], 2), round(t['total_s'], 1), r['loops']['accepted'])" "$out/run.json")
    e=$("$bin" eval --gt "$d/gt.tum" "$out/trajectory.tum" --json | python3 -c "import json,sys
d = json.load(sys.stdin)['results'][0]
print(round(d['ape.trans.rmse'] * 100, 3), round(d['end_to_end.m'] * 100, 2))")
    echo "$s $leaf $w $e $cpu"
    sum=$(python3 -c "print($sum + ${e%% *})"); n=$((n + 1))
  done
  [ "$n" -gt 0 ] && echo "$s mean ATE $(python3 -c "print(round($sum / $n, 2))") cm over $n runs"
done
