"""Consistency checks shared by the tests and `python -m mmsim.checks DIR`.

map_sharpness(): deskew every point with the ground-truth pose at its own
timestamp, the true extrinsic and the true clock offset, accumulate, and
measure point-to-plane residuals against the analytic wall planes of the scene.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from . import readback as rb
from .scenes import SCENARIOS


def scene_for(meta):
    ss = np.random.SeedSequence([meta["seed"], sum(map(ord, meta["scenario"]))])
    rs = [np.random.default_rng(s) for s in ss.spawn(8)]
    return SCENARIOS[meta["scenario"]][0](rs[0]).finalize()


def bag_path(d: Path, fmt="ros1"):
    name = d.name
    return {"ros1": d / f"{name}.bag", "ros2": d / f"{name}_ros2", "mcap": d / f"{name}.mcap",
            "db3": d / f"{name}_ros2_sqlite3"}[fmt]


def map_sharpness(d, fmt="ros1", every=1, sub=3, gate=0.3, variants=("true",), min_rate_deg=0.0,
                  moving_only=True):
    """Returns {variant: {sensor: dict(mean_abs, rms, n)}}.

    variants: 'true' (per-point times, true extrinsics/offsets), 'header' (all points
    at the header stamp / timebase), 'rot1' (extrinsic yawed by 1 deg),
    'nooffset' (clock offset ignored).  Only sweeps whose GT yaw rate at the stamp
    exceeds `min_rate_deg` deg/s (and after the static start, if moving_only)."""
    d = Path(d)
    meta = json.loads((d / "meta.json").read_text())
    scene = scene_for(meta)
    gt = rb.GtInterp(d / "gt.tum")
    rig = rb.load_rig(d / "rig.toml")
    t_move = gt.t0 + int(meta["static_start_s"] * 1e9) if moving_only else 0
    R1 = Rotation.from_euler("z", 1.0, degrees=True).as_matrix()
    acc = {v: {"velodyne": [], "livox": []} for v in variants}
    cnt = {}
    # GT yaw rate for gating
    ts = gt.ts
    yaw = np.unwrap(Rotation.from_quat(gt.q).as_euler("ZYX")[:, 0])
    rate = np.abs(np.gradient(yaw, ts)) * 180 / np.pi

    def fast(t_ns):
        t = (t_ns - gt.t0) * 1e-9
        return np.interp(t, ts, rate) >= min_rate_deg

    for topic, ty, log_ns, raw, r1 in rb.iter_raw(bag_path(d, fmt), ["/velodyne_points", "/livox/lidar"]):
        cnt[topic] = cnt.get(topic, 0) + 1
        if cnt[topic] % every:
            continue
        if topic == "/velodyne_points":
            pc = rb.decode_pointcloud2(raw, r1)
            st = pc["header"]["stamp_ns"] + int(round(rig["velodyne"]["time_offset_s"] * 1e9))
            if st - 100_000_000 < t_move or not fast(st):
                continue
            pc["points"] = pc["points"][::sub]
            for v in variants:
                rv = dict(rig["velodyne"])
                if v == "nooffset":
                    rv["time_offset_s"] = 0.0
                P = rb.velodyne_world_points(pc, rv, gt, use_point_time=(v != "header"),
                                             R_err=R1 if v == "rot1" else None)
                acc[v]["velodyne"].append(P)
        else:
            cm = rb.decode_custom(raw, r1)
            st = cm["timebase"] + int(round(rig["livox"]["time_offset_s"] * 1e9))
            if st < t_move or not fast(st + 50_000_000):
                continue
            cm["points"] = cm["points"][::sub]
            for v in variants:
                rl = dict(rig["livox"])
                if v == "nooffset":
                    rl["time_offset_s"] = 0.0
                P = rb.livox_world_points(cm, rl, gt, use_point_time=(v != "header"),
                                          R_err=R1 if v == "rot1" else None)
                acc[v]["livox"].append(P)
    out = {}
    for v in variants:
        out[v] = {}
        for s, lst in acc[v].items():
            if not lst:
                continue
            P = np.concatenate(lst)
            r = rb.wall_residuals(scene, P, gate=gate)
            out[v][s] = dict(mean_abs=float(np.abs(r).mean()), rms=float(np.sqrt((r ** 2).mean())),
                             n=int(len(r)), n_points=int(len(P)))
    return out


def main(argv=None):
    argv = argv or sys.argv[1:]
    for d in argv:
        res = map_sharpness(d, variants=("true", "header", "rot1"))
        print(d, json.dumps(res, indent=1))


if __name__ == "__main__":
    main()
