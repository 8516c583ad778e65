#!/usr/bin/env python3
"""Markdown table from scripts/bench_accuracy.sh results (standard library only).

usage: summarize_accuracy.py RESULTS_DIR SIM_DIR scenario...
"""
import json
import os
import sys

MODE_NAMES = {"fused": "mmslam HVI", "vi": "mmslam VI", "hi": "mmslam HI", "v": "mmslam V", "h": "mmslam H"}


def load(path):
    try:
        with open(path) as f:
            return json.load(f)
    except (OSError, ValueError):
        return None


def kiss_rows(sim):
    """KISS-ICP rows written by scripts/kiss_baseline.sh (scenario -> (ATE, end drift))."""
    rows = {}
    path = os.path.join(sim, "kiss_results_default.md")
    if not os.path.exists(path):
        return rows
    for line in open(path):
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) >= 6 and cells[0] not in ("scenario", "---") and not cells[0].startswith("-"):
            try:
                rows[cells[0]] = (float(cells[2]), float(cells[5]))
            except ValueError:
                pass
    return rows


def main():
    out, sim, scenarios = sys.argv[1], sys.argv[2], sys.argv[3:]
    kiss = kiss_rows(sim)
    print("| scenario | method | ATE RMSE [cm] | end-to-end [cm] | end-to-end [% path] | status | ms/sweep | RT factor | peak RSS [MB] |")
    print("|---|---|---|---|---|---|---|---|---|")
    for s in scenarios:
        if s in kiss:
            ate, drift = kiss[s]
            print(f"| {s} | KISS-ICP (V) | {ate * 100:.1f} | {drift * 100:.1f} | | | | | |")
        modes = sorted(os.listdir(os.path.join(out, s))) if os.path.isdir(os.path.join(out, s)) else []
        for m in sorted(modes, key=lambda m: list(MODE_NAMES).index(m) if m in MODE_NAMES else 99):
            d = os.path.join(out, s, m)
            ev = load(os.path.join(d, "eval.json"))
            run = load(os.path.join(d, "run.json")) or {}
            res = (ev or {}).get("results", [{}])[0] if ev else {}
            status = run.get("status", {}).get("verdict", "failed")
            tim = run.get("timings", {})
            wall_rss = open(os.path.join(d, "time.txt")).read().split() if os.path.exists(os.path.join(d, "time.txt")) else []
            rss = f"{int(wall_rss[-1]) / 1024:.0f}" if len(wall_rss) >= 2 and wall_rss[-1].isdigit() else ""
            ate = res.get("ape.trans.rmse")
            e2e = res.get("end_to_end.m")
            pct = res.get("end_to_end.percent_of_path")
            fmt = lambda v, k=100, p=1: f"{v * k:.{p}f}" if isinstance(v, (int, float)) else "n/a"
            print(f"| {s} | {MODE_NAMES.get(m, m)} | {fmt(ate)} | {fmt(e2e)} | {fmt(pct, 1, 2)} | {status} | "
                  f"{fmt(tim.get('ms_per_sweep'), 1, 1)} | {fmt(tim.get('realtime_factor'), 1, 1)} | {rss} |")


if __name__ == "__main__":
    main()
