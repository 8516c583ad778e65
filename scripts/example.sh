#!/usr/bin/env bash
# Builds mmslam and runs the main job on the bundled example recording (testdata/tiny), then
# scores the trajectory against the simulator's ground truth.
set -euo pipefail
cd "$(dirname "$0")/.."
out=${1:-out/example}
cargo build --release -q -p mmslam-cli
bin=$(cargo metadata --format-version 1 --no-deps 2>/dev/null | python3 -c 'import json,sys; print(json.load(sys.stdin)["target_directory"])')/release/mmslam
"$bin" topics testdata/tiny/tiny.mcap
"$bin" run testdata/tiny/tiny.mcap --rig testdata/tiny/rig.toml --config testdata/tiny/mmslam.toml --out "$out"
"$bin" eval --gt testdata/tiny/gt.tum "$out/trajectory.tum"
echo "outputs in $out: $(ls "$out" | tr '\n' ' ')"
