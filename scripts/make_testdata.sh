#!/usr/bin/env bash
# Regenerates the committed tiny set testdata/tiny (deterministic; needs the simulator venv).
#   bash scripts/make_testdata.sh            # uses .venv/bin/python or $PYTHON
# Full sequence in the bare MCAP tiny.mcap (zstd chunks); the ROS 1 bag, the ROS 2 MCAP bag,
# the ROS 2 sqlite3 bag and the ROS1-encoded MCAP hold the first 0.3 s (a prefix of the same
# message stream) to keep testdata/ well under 5 MB.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-.venv/bin/python}
rm -rf testdata/tiny
mkdir -p testdata
$PY scripts/simulate.py --scenario tiny --out testdata --seed 7 --static-s 1.6 --end-still-s 0.4 \
  --velodyne-points-scale 0.12 --livox-points-scale 0.06 \
  --formats ros1,ros2,mcap,db3,ros1mcap --ros1-compression bz2 --ros2-compress \
  --head-s 0.3 --head-formats ros1,ros2,db3,ros1mcap --threads 1
PYTHONPATH=scripts $PY -m mmsim.expected testdata/tiny
PYTHONPATH=scripts $PY scripts/plot_scenes.py testdata/tiny --map-every 1 --out docs/img/tiny.png --dpi 80
du -sh testdata/tiny testdata
