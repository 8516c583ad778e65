#!/usr/bin/env bash
# Whole-run benchmark (issue 9): mmslam in each mode and the peers KISS-ICP, RKO-LIO and GenZ-LIO
# on the same simulator bag, each under /usr/bin/time -v, scored with `mmslam eval --gt gt.tum`.
#   scripts/bench.sh SCENARIO_DIR [--modes fused,velodyne,livox] [--peers kiss,rko,genz] [--out DIR]
#                    [--threads N] [--peer-threads 2] [--kiss-config default|indoor] [--rko-config default|indoor] [--no-loops]
#                    [--nice 10] [--repeat N] [--mmslam-config FILE] [--label TEXT]
# SCENARIO_DIR is a simulator output folder (data/sim/<s>/: <s>.bag, rig.toml, gt.tum,
# gt_velodyne_sweeps.tum). Writes OUT (default results/bench/<s>)/{bench.json,bench.md,bench_<s>.png}
# and prints the table and the ratios "peer time / mmslam fused time". With --repeat N every tool
# runs N times, round robin, and each row is its median-wall run (the VM's speed drifts).
# Needs .venv-peers (kiss-icp, rko-lio, matplotlib, scipy, PyYAML) and .venv-genz (genz-lio);
# install commands in docs/benchmarks.md. A missing or failing peer gives a row saying so.
# MMSLAM_BIN=path skips the build and uses that binary; otherwise it is built with the cargo
# profile MMSLAM_PROFILE (default release-lto, the fastest; `release` for the everyday build).
set -euo pipefail
cd "$(dirname "$0")/.."
[ $# -ge 1 ] || { sed -n 2,14p "$0" >&2; exit 2; }
if [ -z "${MMSLAM_BIN:-}" ]; then
  profile=${MMSLAM_PROFILE:-release-lto}
  cargo build --profile "$profile" -q -p mmslam-cli
  MMSLAM_BIN=$(cargo metadata --format-version 1 --no-deps | python3 -c \
    'import json,sys; print(json.load(sys.stdin)["target_directory"])')/$profile/mmslam
fi
PY=.venv-peers/bin/python
[ -x "$PY" ] || { echo "bench.sh: $PY missing (see docs/benchmarks.md); the peers and the plot need it" >&2; exit 1; }
exec "$PY" scripts/bench.py --bin "$MMSLAM_BIN" --command "scripts/bench.sh $*" "$@"
