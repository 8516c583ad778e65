#!/usr/bin/env bash
# Speed, memory and accuracy of configurations, run one after the other in alternating rounds
# (so that the drift of a shared machine spreads over all of them), then the medians. One line
# per run: scenario, configuration, process wall [s], user + sys CPU [s], max RSS [MB], ATE
# RMSE [cm] (`mmslam eval`, SE(3)-aligned), the trajectory's md5 (equal md5 = the same
# trajectory); then one line of medians per scenario and configuration.
#   scripts/config_sweep.sh BIN ROUNDS "CONFIG..." SCENARIO...
#   e.g. scripts/config_sweep.sh target/release-lto/mmslam 3 "- scripts/mmslam_fast.toml" \
#          office hall
# CONFIG is a TOML file for --config, or - for the defaults. Scenarios are folders of SIM
# (default data/sim) with <s>.bag or <s>.mcap, rig.toml and gt.tum. Not a test: numbers for
# docs/benchmarks.md.
set -euo pipefail
cd "$(dirname "$0")/.."
. scripts/scenario_bag.sh
bin=$1; rounds=$2; configs=$3; shift 3
sim=${SIM:-data/sim}
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
: > "$tmp/rows"
for s in "$@"; do
  d=$sim/$s
  bag=$(scenario_bag "$d" "$s") || exit 2
  for r in $(seq "$rounds"); do
    for c in $configs; do
      args=()
      [ "$c" != "-" ] && args=(--config "$c")
      out=$tmp/out; rm -rf "$out"
      if ! /usr/bin/time -f "%e %U %S %M" -o "$tmp/time" "$bin" run "$bag" --rig "$d/rig.toml" \
          "${args[@]}" --out "$out" > /dev/null 2> "$tmp/log"; then
        echo "$s $c FAILED: $(tail -1 "$tmp/log")"; continue
      fi
      # "-" when the trajectory cannot be scored (e.g. a straight line: no SE(3) alignment)
      ate=-
      if "$bin" eval --gt "$d/gt.tum" "$out/trajectory.tum" --json > "$tmp/eval" 2> "$tmp/log"; then
        ate=$(python3 -c "import json,sys
print(round(100 * json.load(open(sys.argv[1]))['results'][0]['ape.trans.rmse'], 3))" "$tmp/eval")
      fi
      md5=$(md5sum < "$out/trajectory.tum" | cut -c1-8)
      row=$(awk -v s="$s" -v c="$c" -v a="$ate" -v m="$md5" \
        '{printf "%s %s wall %.2f cpu %.2f rss_mb %.0f ate_cm %s md5 %s", s, c, $1, $2 + $3, $4 / 1024, a, m}' \
        "$tmp/time")
      echo "$row"
      echo "$row" >> "$tmp/rows"
    done
  done
done
python3 - "$tmp/rows" <<'EOF'
import collections, statistics, sys
runs = collections.OrderedDict()
for line in open(sys.argv[1]):
    f = line.split()
    runs.setdefault((f[0], f[1]), []).append((float(f[3]), float(f[5]), float(f[7]), f[9], f[11]))
print("median of each: scenario config wall_s cpu_s max_rss_mb ate_cm (trajectories)")
for (s, c), v in runs.items():
    med = lambda i: statistics.median(x[i] for x in v)
    md5 = sorted({x[4] for x in v})
    print(f"{s} {c} {med(0):.2f} {med(1):.2f} {max(x[2] for x in v):.0f} {v[0][3]} "
          f"({len(v)} runs, md5 {' '.join(md5)})")
EOF
