#!/usr/bin/env bash
# Deterministic cost of one iteration of a divan benchmark, for exact micro-optimizations that
# wall or CPU time on a shared VM cannot resolve (its speed drifts by tens of percent):
#   scripts/bench_instructions.sh BENCH FILTER [BENCH FILTER ...]
# e.g. scripts/bench_instructions.sh features vlp16_sweep features livox_sweep
# Builds `cargo bench --bench BENCH --no-run`, runs the benchmarks matching FILTER on one thread
# under cachegrind with 5 and with 25 one-iteration samples, and prints the difference per
# iteration (setup and warm-up cancel): instructions, D1 misses, last-level misses, and
# "cycles" estimated as Ir + 10 * D1 misses + 100 * LL misses. Needs valgrind. To compare two
# versions, run it on each (e.g. in a `git worktree`); the counts repeat from run to run
# within about 0.05 % (thread start-up and the scheduler vary a little).
set -euo pipefail
cd "$(dirname "$0")/.."
[ $# -ge 2 ] && [ $(($# % 2)) -eq 0 ] || { sed -n 2,11p "$0" >&2; exit 2; }
command -v valgrind >/dev/null || { echo "bench_instructions.sh: valgrind not found" >&2; exit 1; }
export GLIBC_TUNABLES=glibc.malloc.mmap_threshold=33554432:glibc.malloc.trim_threshold=268435456
export RAYON_NUM_THREADS=1
counts() { # BIN FILTER SAMPLES -> "Ir D1 LL"
  valgrind --tool=cachegrind --cache-sim=yes --cachegrind-out-file=/dev/null \
    "$1" "$2" --bench --sample-count "$3" --sample-size 1 2>&1 >/dev/null |
    awk -F: '/ I *refs:/ {ir=$2} /D1  misses:/ {d1=$2} /LLd misses:/ {ll=$2}
      END {gsub(/,/, "", ir); gsub(/,/, "", d1); gsub(/,/, "", ll)
        split(ir, i, " "); split(d1, d, " "); split(ll, l, " "); print i[1], d[1], l[1]}'
}
while [ $# -ge 2 ]; do
  bench=$1 filter=$2; shift 2
  bin=$(cargo bench --bench "$bench" --no-run --message-format=json 2>/dev/null |
    python3 -c 'import json,sys
for l in sys.stdin:
    m = json.loads(l)
    if m.get("reason") == "compiler-artifact" and m.get("executable") and m["target"]["kind"] == ["bench"]:
        print(m["executable"])' | tail -1)
  [ -x "$bin" ] || { echo "bench_instructions.sh: no binary for bench $bench" >&2; exit 1; }
  read -r a_ir a_d1 a_ll <<< "$(counts "$bin" "$filter" 5)"
  read -r z_ir z_d1 z_ll <<< "$(counts "$bin" "$filter" 25)"
  ir=$(( (z_ir - a_ir) / 20 )) d1=$(( (z_d1 - a_d1) / 20 )) ll=$(( (z_ll - a_ll) / 20 ))
  printf '%s/%s per iteration: %d instructions, %d D1 misses, %d LL misses, ~%d cycles\n' \
    "$bench" "$filter" "$ir" "$d1" "$ll" $(( ir + 10 * d1 + 100 * ll ))
done
