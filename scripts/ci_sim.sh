#!/usr/bin/env bash
# Simulator part of CI (meant to be called from .ci/run):
#   1. creates .venv (if missing) from scripts/requirements.txt
#   2. runs the simulator tests (pytest, ~1-2 min)
#   3. generates the short/light accuracy-test scenarios into data/sim_ci (~1-3 min)
# Exit code != 0 on any failure.
set -euo pipefail
cd "$(dirname "$0")/.."
if [ ! -x .venv/bin/python ]; then
  python3 -m venv .venv
  .venv/bin/pip install -q -r scripts/requirements.txt
fi
export PYTHON=.venv/bin/python
bash scripts/gen_scenarios.sh data/sim_ci --ci
MMSIM_SHORT_DIR=data/sim_ci PYTHONPATH=scripts .venv/bin/python -m pytest -q scripts/tests
