#!/usr/bin/env bash
# Runs every test of mmslam on a fresh machine: installs what the tests need (system library for
# ROS 2 sqlite bags, a Python venv for fixture generation and the independent-reader checks),
# generates the short simulator scenarios the accuracy tests use, then runs the Rust and Python
# tests. Usage: scripts/test.sh [--no-lint]
set -euo pipefail
cd "$(dirname "$0")/.."
lint=1
[ "${1:-}" = "--no-lint" ] && lint=0

step() { printf '\n==> %s\n' "$*"; }

step "system packages"
if ! pkg-config --exists sqlite3 2>/dev/null && [ ! -e /usr/include/sqlite3.h ]; then
  if command -v apt-get >/dev/null && [ "$(id -u)" = 0 ]; then
    apt-get update -qq && apt-get install -y -qq libsqlite3-dev pkg-config >/dev/null
  else
    echo "libsqlite3-dev is missing; install it or build with --features bundled-sqlite" >&2
    exit 1
  fi
fi

step "python venv (.venv)"
if [ ! -x .venv/bin/python ]; then
  python3 -m venv .venv
fi
.venv/bin/pip install -q --disable-pip-version-check -r scripts/requirements.txt -r scripts/requirements-test.txt

step "simulator scenarios for the accuracy tests (data/sim-ci)"
if [ -x scripts/gen_scenarios.sh ]; then
  PYTHON=.venv/bin/python scripts/gen_scenarios.sh data/sim-ci --ci
fi

if [ "$lint" = 1 ]; then
  step "cargo fmt --check"
  cargo fmt --all -- --check
  step "cargo clippy"
  cargo clippy --release --all-targets -- -D warnings
fi

step "cargo test"
cargo test --release --workspace

step "python tests"
# The binary `cargo test --release --workspace` built; without this the Python tests would
# build it again with another feature set.
export MMSLAM_BIN="$PWD/${CARGO_TARGET_DIR:-target}/release/mmslam"
case "${CARGO_TARGET_DIR:-}" in /*) MMSLAM_BIN="$CARGO_TARGET_DIR/release/mmslam" ;; esac
set +e
.venv/bin/python -m pytest -q scripts/tests
rc=$?
set -e
# pytest exit 5 = no tests collected; anything else non-zero is a failure.
if [ "$rc" -ne 0 ] && [ "$rc" -ne 5 ]; then exit "$rc"; fi
echo "all tests passed"
