#!/usr/bin/env python3
"""Markdown tables from scripts/bench_accuracy.sh results (standard library only): one row per
scenario and mode, then the means over the seeds of each scenario (`<s>_seed<N>` folders count
as seeds of `<s>`) and the fused-vs-V+IMU count.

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


def base_name(s):
    """`office_seed2` -> `office`: other seeds of a scenario share its summary row."""
    head, sep, tail = s.rpartition("_seed")
    return head if sep and tail.isdigit() else s


def fmt(v, k=100, p=3):
    return f"{v * k:.{p}f}" if isinstance(v, (int, float)) else "n/a"


def main():
    out, sim, scenarios = sys.argv[1], sys.argv[2], sys.argv[3:]
    kiss = kiss_rows(sim)
    results = {}  # (base scenario, mode) -> [(ATE m, e2e m)]
    print("| scenario | method | ATE RMSE [cm] | end-to-end [cm] | end-to-end [% path] | status | CPU [s] | peak RSS [MB] |")
    print("|---|---|---|---|---|---|---|---|")
    for s in scenarios:
        if s in kiss:
            ate, drift = kiss[s]
            print(f"| {s} | KISS-ICP (V) | {ate * 100:.1f} | {drift * 100:.1f} | | | | |")
        modes = sorted(os.listdir(os.path.join(out, s))) if os.path.isdir(os.path.join(out, s)) else []
        for m in sorted(modes, key=lambda m: list(MODE_NAMES).index(m) if m in MODE_NAMES else 99):
            d = os.path.join(out, s, m)
            ev = load(os.path.join(d, "eval.json"))
            run = load(os.path.join(d, "run.json")) or {}
            res = (ev or {}).get("results", [{}])[0] if ev else {}
            status = run.get("status", {}).get("verdict", "failed")
            # time.txt: wall, user, sys [s], max RSS [KB] (older runs: wall and RSS only).
            t = open(os.path.join(d, "time.txt")).read().split() if os.path.exists(os.path.join(d, "time.txt")) else []
            cpu = f"{float(t[1]) + float(t[2]):.1f}" if len(t) >= 4 else ""
            rss = f"{int(t[-1]) / 1024:.0f}" if len(t) >= 2 and t[-1].isdigit() else ""
            ate = res.get("ape.trans.rmse")
            e2e = res.get("end_to_end.m")
            pct = res.get("end_to_end.percent_of_path")
            if isinstance(ate, (int, float)) and isinstance(e2e, (int, float)):
                results.setdefault((base_name(s), m), []).append((ate, e2e))
            print(f"| {s} | {MODE_NAMES.get(m, m)} | {fmt(ate)} | {fmt(e2e)} | {fmt(pct, 1, 2)} | {status} | "
                  f"{cpu} | {rss} |")
    bases = list(dict.fromkeys(base_name(s) for s in scenarios))
    if not any(len(v) > 1 for v in results.values()) and not any(
            (b, "fused") in results and (b, "vi") in results for b in bases):
        return
    print()
    print("Means over the seeds of each scenario (ATE / end-to-end, cm; n = seeds):")
    print()
    modes = [m for m in MODE_NAMES if any((b, m) in results for b in bases)]
    print("| scenario | " + " | ".join(MODE_NAMES[m] for m in modes) + " |")
    print("|---|" + "---|" * len(modes))
    for b in bases:
        cells = []
        for m in modes:
            r = results.get((b, m), [])
            cells.append(f"{fmt(sum(a for a, _ in r) / len(r))} / {fmt(sum(e for _, e in r) / len(r))} (n={len(r)})"
                         if r else "")
        print(f"| {b} | " + " | ".join(cells) + " |")
    both = [b for b in bases if (b, "fused") in results and (b, "vi") in results]
    if both:
        def mean(b, m, i):
            r = results[(b, m)]
            return sum(x[i] for x in r) / len(r)
        ate_wins = [b for b in both if mean(b, "fused", 0) < mean(b, "vi", 0)]
        e2e_wins = [b for b in both if mean(b, "fused", 1) < mean(b, "vi", 1)]
        print()
        print(f"Fused lower than V+IMU by mean ATE on {len(ate_wins)} of {len(both)} "
              f"({', '.join(ate_wins) or 'none'}), by mean end-to-end on {len(e2e_wins)} of "
              f"{len(both)} ({', '.join(e2e_wins) or 'none'}).")


if __name__ == "__main__":
    main()
