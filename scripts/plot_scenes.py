#!/usr/bin/env python3
"""Top-view PNG of a generated scenario: scene primitives, ground height, ground-truth
trajectory and (optionally) the VLP-16 map accumulated with the ground truth.

  python scripts/plot_scenes.py DIR/<scenario> [--out docs/img/<scenario>.png] [--map-every N]
"""

import argparse
import json
import math
import os
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.patches import Circle, Polygon  # noqa: E402

from mmsim import readback as rb  # noqa: E402
from mmsim.scenes import SCENARIOS  # noqa: E402


def scene_of(meta):
    ss = np.random.SeedSequence([meta["seed"], sum(map(ord, meta["scenario"]))])
    rs = [np.random.default_rng(s) for s in ss.spawn(8)]
    return SCENARIOS[meta["scenario"]][0](rs[0]).finalize()


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("dir")
    ap.add_argument("--out", default=None)
    ap.add_argument("--map-every", type=int, default=5, help="use every N-th VLP sweep for the map (0: none)")
    ap.add_argument("--dpi", type=int, default=110)
    a = ap.parse_args()
    d = Path(a.dir)
    meta = json.loads((d / "meta.json").read_text())
    sc = scene_of(meta)
    x0, y0, x1, y1 = sc.bounds
    w, h = x1 - x0, y1 - y0
    figw = 10.0
    figh = max(3.0, min(9.0, figw * h / w + 1.2))
    fig, ax = plt.subplots(figsize=(figw, figh))
    H = sc.ground_h
    c = sc.ground_cell
    ext = (sc.ground_x0, sc.ground_x0 + c * (H.shape[0] - 1), sc.ground_y0, sc.ground_y0 + c * (H.shape[1] - 1))
    im = ax.imshow(H.T, origin="lower", extent=ext, cmap="Greys", alpha=0.55, interpolation="bilinear")
    cb = fig.colorbar(im, ax=ax, fraction=0.03, pad=0.01)
    cb.set_label("ground height [m]")
    walls = set(sc.walls)
    for k in range(sc.n_prims):
        cen = sc.a_center[k]
        if sc.a_kind[k] == 0:
            R = sc.a_rot[k]
            hh = sc.a_half[k]
            if cen[2] - hh[2] > 2.2:  # ceiling-mounted things
                continue
            if sc.labels[k] in ("ceiling", "roof") or (sc.labels[k] == "truss"):
                continue
            corners = np.array([[sx * hh[0], sy * hh[1], 0] for sx, sy in ((-1, -1), (1, -1), (1, 1), (-1, 1))])
            P = corners @ R.T + cen
            col = "tab:blue" if k in walls else "tab:orange"
            ax.add_patch(Polygon(P[:, :2], closed=True, fc=col, ec="k", lw=0.3, alpha=0.55 if k in walls else 0.5))
        else:
            ax.add_patch(Circle(cen[:2], sc.a_rad[k], fc="tab:green", ec="k", lw=0.3, alpha=0.6))
    if a.map_every > 0 and (d / f"{d.name}.bag").exists():
        gt = rb.GtInterp(d / "gt.tum")
        rig = rb.load_rig(d / "rig.toml")
        P = []
        for i, (topic, ty, ts, raw, r1) in enumerate(rb.iter_raw(d / f"{d.name}.bag", ["/velodyne_points"])):
            if i % a.map_every:
                continue
            pc = rb.decode_pointcloud2(raw, r1)
            P.append(rb.velodyne_world_points(pc, rig["velodyne"], gt)[::4])
        if P:
            P = np.concatenate(P)
            zg = sc.ground_height(P[:, 0], P[:, 1])
            sel = (P[:, 2] - zg > 0.15) & (P[:, 2] - zg < 2.2)
            ax.scatter(P[sel, 0], P[sel, 1], s=0.05 if sel.sum() > 200000 else 0.6, c="k", alpha=0.35, lw=0, rasterized=True)
            ax.plot([], [], "k.", ms=3, label="VLP-16 map (GT poses, 0.15-2.2 m above ground)")
    t_ns, p, q = rb.load_tum(d / "gt.tum")
    ax.plot(p[:, 0], p[:, 1], "r-", lw=1.0, label="ground-truth trajectory")
    ax.plot(p[0, 0], p[0, 1], "r^", ms=7, label="start = end")
    # heading arrows every ~10 s
    from scipy.spatial.transform import Rotation

    R = Rotation.from_quat(q).as_matrix()
    step = max(1, len(p) // 25)
    L = 0.04 * max(w, h)
    for i in range(0, len(p), step):
        ax.arrow(p[i, 0], p[i, 1], L * R[i, 0, 0], L * R[i, 1, 0], head_width=L * 0.35, color="r", lw=0.5)
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    dur = meta["duration_s"]
    ax.set_title(f"{meta['name']}: {meta['scene'].get('notes','')[:90]}\n{dur:.0f} s, seed {meta['seed']}; "
                 "blue = walls/buildings, orange = objects, green = cylinders", fontsize=8)
    ax.legend(loc="upper right", fontsize=7)
    fig.tight_layout()
    out = Path(a.out) if a.out else d / f"{d.name}_top.png"
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=a.dpi)
    print(out)


if __name__ == "__main__":
    main()
