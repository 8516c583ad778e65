#!/usr/bin/env python3
"""Each accepted loop of a run against the ground truth.

    python3 scripts/loop_errors.py GT.tum RUN_DIR [RUN_DIR ...]

For every accepted loop in RUN_DIR/run.json (`loops.loops`), the measured translation
`candidate_from_query_xyz` is compared with the ground-truth translation of the query body pose
in the candidate's body frame (poses looked up at the two keyframe stamps, nearest ground-truth
stamp). Prints the median and mean error and the last four loops (query->candidate: |error| cm
and its x, y, z in the candidate frame). With loop closure on, the run's end-to-end error is
close to the error of its last loop against the first keyframe (docs/benchmarks.md).
Needs numpy and scipy (scripts/requirements.txt).
"""
import json
import sys

import numpy as np
from scipy.spatial.transform import Rotation


def main(argv):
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
            err = (np.array(lp["candidate_from_query_xyz"]) - r_c.inv().apply(t_q - t_c)) * 100
            rows.append((lp["query"], lp["candidate"], np.linalg.norm(err), err))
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
