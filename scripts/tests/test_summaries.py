"""scripts/summarize_accuracy.py: seed means and the fused-vs-V+IMU count; scripts/loop_errors.py:
per-loop errors against the ground truth."""
import json
import subprocess
import sys

from conftest import SCRIPTS


def write_run(d, ate_m, e2e_m):
    d.mkdir(parents=True)
    (d / "eval.json").write_text(json.dumps(
        {"results": [{"ape.trans.rmse": ate_m, "end_to_end.m": e2e_m, "end_to_end.percent_of_path": 0.1}]}))
    (d / "run.json").write_text(json.dumps({"status": {"verdict": "ok"}}))
    (d / "time.txt").write_text("10.0 7.5 0.5 102400\n")


def test_seed_means_and_fused_count(tmp_path):
    runs = {  # scenario -> mode -> (ATE m, e2e m)
        "office": {"fused": (0.010, 0.002), "vi": (0.012, 0.001)},
        "office_seed2": {"fused": (0.008, 0.004), "vi": (0.010, 0.004)},
        "hall": {"fused": (0.007, 0.003), "vi": (0.005, 0.002)},
    }
    for s, modes in runs.items():
        for m, (ate, e2e) in modes.items():
            write_run(tmp_path / s / m, ate, e2e)
    out = subprocess.run([sys.executable, str(SCRIPTS / "summarize_accuracy.py"), str(tmp_path), str(tmp_path),
                          *runs], capture_output=True, text=True, check=True).stdout
    assert "| office_seed2 | mmslam HVI | 0.800 | 0.400 | 0.10 | ok | 8.0 | 100 |" in out
    # office: fused mean 0.900 / 0.300, V+IMU 1.100 / 0.250 cm.
    assert "| office | 0.900 / 0.300 (n=2) | 1.100 / 0.250 (n=2) |" in out
    assert "| hall | 0.700 / 0.300 (n=1) | 0.500 / 0.200 (n=1) |" in out
    assert ("Fused lower than V+IMU by mean ATE on 1 of 2 (office), "
            "by mean end-to-end on 0 of 2 (none).") in out


def test_loop_errors_against_ground_truth(tmp_path):
    # Ground truth: identity rotation, the query 1 m ahead of the candidate in x.
    (tmp_path / "gt.tum").write_text("0.0 0 0 0 0 0 0 1\n10.0 1 0 0 0 0 0 1\n")
    loop = {"query": 5, "candidate": 0, "query_stamp_s": 10.0, "candidate_stamp_s": 0.0, "distance_m": 1.0,
            "accepted": True, "overlap": 0.99, "candidate_from_query_xyz": [1.003, 0.0, -0.004],
            "cross_check_overlap": 0.95, "cross_check_xyz": [1.0, 0.001, 0.0]}
    rejected = dict(loop, accepted=False, candidate_from_query_xyz=[3.0, 0.0, 0.0])
    run = tmp_path / "run"
    run.mkdir()
    (run / "run.json").write_text(json.dumps({"loops": {"loops": [loop, rejected]}}))
    out = subprocess.run([sys.executable, str(SCRIPTS / "loop_errors.py"), "--table", str(tmp_path / "gt.tum"),
                          str(run)], capture_output=True, text=True, check=True).stdout
    # Only the accepted loop counts: |(0.3, 0, -0.4)| = 0.5 cm; its cross-check is off by 0.1 cm.
    assert "1 loops, median 0.50 cm" in out
    assert "err   0.50 cm | cross-check overlap, err 0.950   0.10" in out
