#!/usr/bin/env bash
# Run fuzz targets one after the other (default: all, in priority order), SECONDS each
# (default 600), under nice 15; logs in fuzz/logs/<target>.log (ignored by git).
# Usage: fuzz/run_all.sh [SECONDS] [TARGET...]
set -u
cd "$(dirname "$0")"
secs=${1:-600}
shift || true
targets=("$@")
[ ${#targets[@]} -eq 0 ] && targets=(mcap ros1 pointcloud2 livox imu ros2_sqlite rig config trajectory pointfile)
mkdir -p logs
for t in "${targets[@]}"; do
    mkdir -p "grown/$t"
    echo "== $t start $(date -u +%FT%TZ)" | tee -a logs/summary.txt
    RUSTC_BOOTSTRAP=1 nice -n 15 cargo fuzz run -O -a --codegen-units 16 "$t" "grown/$t" "corpus/$t" -- \
        -rss_limit_mb=2048 -timeout=10 -max_total_time="$secs" -print_final_stats=1 \
        > "logs/$t.log" 2>&1
    rc=$?
    echo "== $t end $(date -u +%FT%TZ) exit $rc; $(grep -E '^#[0-9]+' "logs/$t.log" | tail -1)" | tee -a logs/summary.txt
    grep -E 'stat::number_of_executed_units|stat::average_exec_per_sec|stat::peak_rss_mb' "logs/$t.log" | tee -a logs/summary.txt
done
