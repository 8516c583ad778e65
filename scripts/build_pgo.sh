#!/usr/bin/env bash
# Builds a profile-guided (PGO) `release-lto` mmslam: an instrumented build runs `mmslam run`
# on training recordings, LLVM merges the profiles, and the final build uses them. PGO changes
# only inlining and code layout: the outputs are byte-identical to the plain `release-lto`
# binary (checked in docs/benchmarks.md, twenty-seventh session); the CPU time is what changes.
#
#   scripts/build_pgo.sh [BAG_DIR ...]
#     BAG_DIR: a folder with rig.toml, <name>.bag or <name>.mcap and optionally mmslam.toml (a
#              simulator scenario, or your own recording with its rig); default testdata/tiny
#              (the bundled example).
#              Train on recordings like the ones you will process, ideally not the ones you
#              benchmark on.
#   prints the path of the binary: target/pgo/release-lto/mmslam
#
# Needs the `llvm-tools` rustup component (`rustup component add llvm-tools`; its
# llvm-profdata must match rustc's LLVM, a distribution's llvm-profdata usually does not) or
# LLVM_PROFDATA=path. SQLite is built from source (`bundled-sqlite`): an instrumented build keeps
# rusqlite calls that an older system libsqlite3 does not have. Two full LTO builds: 9.6
# minutes on 2 cores.
set -euo pipefail
dirs=()
for d in "$@"; do dirs+=("$(realpath "$d")"); done   # before the cd: paths relative to the caller
cd "$(dirname "$0")/.."
root=$PWD
[ ${#dirs[@]} -eq 0 ] && dirs=(testdata/tiny)

host=$(rustc -vV | sed -n 's/^host: //p')
profdata=${LLVM_PROFDATA:-$(rustc --print sysroot)/lib/rustlib/$host/bin/llvm-profdata}
if [ ! -x "$profdata" ]; then
  echo "build_pgo: no llvm-profdata at $profdata: run 'rustup component add llvm-tools'" \
       "or set LLVM_PROFDATA" >&2
  exit 2
fi

. scripts/scenario_bag.sh
bags=()   # one per dir: <name>.bag or <name>.mcap as for the scenario scripts, else the first
for d in "${dirs[@]}"; do
  [ -d "$d" ] || { echo "build_pgo: no folder $d" >&2; exit 2; }
  bag=$(scenario_bag "$d" "$(basename "$d")" 2> /dev/null) \
    || bag=$(find "$d" -maxdepth 1 \( -name '*.bag' -o -name '*.mcap' \) | sort | head -n 1)
  [ -n "$bag" ] || { echo "build_pgo: no .bag or .mcap in $d" >&2; exit 2; }
  [ -f "$d/rig.toml" ] || { echo "build_pgo: no rig.toml in $d" >&2; exit 2; }
  bags+=("$bag")
done

work="$root/target/pgo-profiles"
rm -rf "$work" && mkdir -p "$work/raw" "$work/out"
echo "build_pgo: instrumented build (target/pgo-gen)" >&2
RUSTFLAGS="-Cprofile-generate=$work/raw" CARGO_TARGET_DIR="$root/target/pgo-gen" \
  cargo build --profile release-lto -q -p mmslam-cli --features mmslam/bundled-sqlite
# The build scripts were instrumented too and left profiles behind: keep only the runs'.
rm -f "$work"/raw/*.profraw
for i in "${!dirs[@]}"; do
  d=${dirs[$i]} bag=${bags[$i]}
  echo "build_pgo: training run on $bag" >&2
  config=()
  [ -f "$d/mmslam.toml" ] && config=(--config "$d/mmslam.toml")
  "$root/target/pgo-gen/release-lto/mmslam" run "$bag" --rig "$d/rig.toml" "${config[@]}" \
    --out "$work/out/$(basename "$d")" > /dev/null
done
"$profdata" merge -o "$work/merged.profdata" "$work/raw"
echo "build_pgo: optimized build (target/pgo)" >&2
RUSTFLAGS="-Cprofile-use=$work/merged.profdata" CARGO_TARGET_DIR="$root/target/pgo" \
  cargo build --profile release-lto -q -p mmslam-cli --features mmslam/bundled-sqlite
echo "$root/target/pgo/release-lto/mmslam"
