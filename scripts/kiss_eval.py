#!/usr/bin/env python3
"""Turns a KISS-ICP run on <scenario>.bag into a TUM trajectory on the ground-truth clock.

KISS-ICP (1.3.0, rosbag loader) writes one pose per /velodyne_points message, in message
order, as world(=first scan)_from_velodyne at the end of the sweep (it deskews to the last
point); its own TUM file is stamped with bag log times and printed with 4 decimals.  We take
the full-precision <stem>_poses.npy and give pose i the stamp of line i of
gt_velodyne_sweeps.tum (the simulator's world_from_velodyne at the last point of sweep i,
stamped with the sweep's header stamp on the IMU clock).  Both trajectories then describe
the velodyne frame, so `evo_ape tum gt_velodyne_sweeps.tum est.tum -a` is exact (the SE(3)
alignment absorbs the different world frames).
  python scripts/kiss_eval.py KISS_RESULT_DIR SCENARIO_DIR OUT_TUM
"""
import sys
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

res, scen, out = Path(sys.argv[1]), Path(sys.argv[2]), Path(sys.argv[3])
npy = sorted(res.glob("*_poses.npy"))[0]
T = np.load(npy)
stamps = [l.split()[0] for l in (scen / "gt_velodyne_sweeps.tum").read_text().splitlines()
          if l and not l.startswith("#")]
assert len(stamps) == len(T), (len(stamps), len(T))
q = Rotation.from_matrix(T[:, :3, :3]).as_quat()
with open(out, "w") as f:
    for s, Ti, qi in zip(stamps, T, q):
        f.write(f"{s} {Ti[0,3]:.6f} {Ti[1,3]:.6f} {Ti[2,3]:.6f} {qi[0]:.9f} {qi[1]:.9f} {qi[2]:.9f} {qi[3]:.9f}\n")
# unaligned end-to-start drift: every scenario ends at its start pose
d = np.linalg.norm(T[-1, :3, 3] - T[0, :3, 3])
ang = np.degrees(Rotation.from_matrix(T[0, :3, :3].T @ T[-1, :3, :3]).magnitude())
print(f"END_DRIFT {d:.4f} m {ang:.3f} deg")
