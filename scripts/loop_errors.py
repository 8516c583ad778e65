#!/usr/bin/env python3
"""Each accepted loop of a run against the ground truth.

    python3 scripts/loop_errors.py GT.tum RUN_DIR [RUN_DIR ...]

For every accepted loop in RUN_DIR/run.json (`loops.loops`), the measured translation
`candidate_from_query_xyz` is compared with the ground-truth translation of the query body pose
in the candidate's body frame (poses looked up at the two keyframe stamps, nearest ground-truth
stamp). Prints the median and mean error and the last four loops (query->candidate: |error| cm
and its x, y, z in the candidate frame). With loop closure on, the run's end-to-end error is
close to the error of its last loop against the first keyframe (docs/benchmarks.md).

With --table, one line per accepted loop: distance between the keyframes before verification,
the submap overlap, the cross-check's overlap with the candidate keyframe alone, and the error of
the measurement and of the cross-check's registration (`cross_check_xyz`).
Needs numpy and scipy (scripts/requirements.txt).
"""
import json
import sys

import numpy as np
from scipy.spatial.transform import Rotation


def main(argv):
    table = "--table" in argv
    argv = [a for a in argv if a != "--table"]
    if len(argv) < 3:
        print(__doc__)
        return 2
    gt = np.loadtxt(argv[1])

    def pose(t):
        i = int(np.argmin(np.abs(gt[:, 0] - t)))
        return Rotation.from_quat(gt[i, 4:8]), gt[i, 1:4]

    for run in argv[2:]:
        loops = json.load(open(f"{run}/run.json"))["loops"]["loops"]
        rows = []
        for lp in loops:
            if not lp["accepted"]:
                continue
            r_c, t_c = pose(lp["candidate_stamp_s"])
            _, t_q = pose(lp["query_stamp_s"])
            truth = r_c.inv().apply(t_q - t_c)
            err = (np.array(lp["candidate_from_query_xyz"]) - truth) * 100
            rows.append((lp["query"], lp["candidate"], np.linalg.norm(err), err))
            if table:
                xc = lp.get("cross_check_overlap", 0.0)
                xc_err = np.linalg.norm((np.array(lp.get("cross_check_xyz", [0, 0, 0])) - truth) * 100)
                xc_text = f"{xc:.3f} {xc_err:6.2f}" if xc > 0 else "    -      -"
                print(f"{lp['query']:5d}->{lp['candidate']:<5d} {lp['distance_m']:6.2f} m "
                      f"overlap {lp['overlap']:.3f} err {np.linalg.norm(err):6.2f} cm | "
                      f"cross-check overlap, err {xc_text}")
        if not rows:
            print(f"{run}: no accepted loops")
            continue
        norms = np.array([r[2] for r in rows])
        last = " ".join(
            f"{q}->{c}: {n:.2f} ({e[0]:.1f}, {e[1]:.1f}, {e[2]:.1f})" for q, c, n, e in rows[-4:]
        )
        print(f"{run}: {len(rows)} loops, median {np.median(norms):.2f} cm, "
              f"mean {norms.mean():.2f} cm; last: {last}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
