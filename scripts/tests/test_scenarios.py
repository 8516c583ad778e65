"""Acceptance checks on short, light versions of the four full scenarios."""

import json

import numpy as np
import pytest

from mmsim import readback as rb
from mmsim.checks import map_sharpness
from mmsim.scenes import SCENARIOS
from mmsim.sim import Config, run
from mmsim.trajectory import build_trajectory

SCEN = ["office", "corridor", "hall", "street"]


@pytest.mark.parametrize("scen", SCEN)
def test_map_sharp(short_runs, scen):
    d = short_runs[scen]
    meta = json.loads((d / "meta.json").read_text())
    res = map_sharpness(d, variants=("true", "rot1"), sub=1)
    print(scen, json.dumps(res))
    for s, sig in (("velodyne", meta["velodyne"]["range_sigma"]), ("livox", meta["livox"]["range_sigma"])):
        r = res["true"][s]
        assert r["n"] > 2000, (s, r)
        assert r["mean_abs"] < 1.5 * sig, (s, r)
        # negative control: the metric sees a 1 deg extrinsic (yaw) error
        assert res["rot1"][s]["mean_abs"] > 1.2 * r["mean_abs"], (s, res["rot1"][s])


def test_negative_control_fails_bound(short_runs):
    """Fast office turns: ignoring per-point times pushes both LiDARs over the bound."""
    d = short_runs["office"]
    meta = json.loads((d / "meta.json").read_text())
    res = map_sharpness(d, variants=("true", "header"), sub=1, min_rate_deg=40.0)
    assert res["header"]["velodyne"]["mean_abs"] > 1.5 * meta["velodyne"]["range_sigma"]
    assert res["header"]["livox"]["mean_abs"] > 1.5 * meta["livox"]["range_sigma"]


def test_clock_offset_variant(tmp_path):
    """Injected velodyne clock offset: stamps shift, the rig holds the offset, the map
    stays sharp with it and gets blurred without it."""
    m = run(Config(scenario="office", out=str(tmp_path), name="office_voff", duration_scale=0.2,
                   points_scale=0.15, velodyne_clock_offset_s=0.023, formats=("ros1",), quiet=True))
    d = tmp_path / "office_voff"
    rig = rb.load_rig(d / "rig.toml")
    assert rig["velodyne"]["time_offset_s"] == 0.023 and rig["livox"]["time_offset_s"] == 0.0
    res = map_sharpness(d, variants=("true", "nooffset"), sub=1, min_rate_deg=40.0)
    sv = m["velodyne"]["range_sigma"]
    assert res["true"]["velodyne"]["mean_abs"] < 1.5 * sv
    assert res["nooffset"]["velodyne"]["mean_abs"] > 1.5 * sv
    # the stamp of the first sweep is 23 ms earlier than in the offset-free run
    t0 = [rb.decode_pointcloud2(raw, r1)["header"]["stamp_ns"]
          for topic, ty, ts, raw, r1 in rb.iter_raw(d / "office_voff.bag", ["/velodyne_points"])][0]
    g = rb.load_tum(d / "gt_velodyne_sweeps.tum")[0][0]
    assert g - t0 == 23_000_000


@pytest.mark.parametrize("scen", SCEN)
def test_static_start_and_return(scen):
    """Full-length trajectories: 3-5 s exactly still, end at the start pose, speeds/rates."""
    from mmsim.sim import STATIC_S

    ss = np.random.SeedSequence([1, sum(map(ord, scen))])
    rs = [np.random.default_rng(s) for s in ss.spawn(8)]
    build, design = SCENARIOS[scen]
    sc = build(rs[0]).finalize()
    dsg, mh, sway = design(sc, STATIC_S[scen])
    tr = build_trajectory(dsg, sc, mh, sway, rng=rs[1])
    t = np.arange(0, tr.duration, 0.005)
    q = tr.q(t)
    st = t < STATIC_S[scen]
    assert 3.0 <= STATIC_S[scen] <= 5.0
    assert np.all(q[st] == q[0])
    assert np.allclose(q[-1, :3], q[0, :3], atol=1e-9)
    assert abs(((q[-1, 3] - q[0, 3]) + np.pi) % (2 * np.pi) - np.pi) < 1e-9
    g, a = tr.imu(t)
    assert np.all(g[st] == 0)
    assert np.allclose(np.linalg.norm(a[st], axis=1), 9.80665)
    v = np.linalg.norm(tr.q(t, 1)[:, :3], axis=1)
    wz = np.abs(g[:, 2]) * 180 / np.pi
    lim = {"office": (0.8, 1.4, 100, 140), "corridor": (1.0, 1.7, 80, 130), "hall": (1.3, 2.0, 50, 120),
           "street": (3.0, 5.0, 15, 60)}[scen]
    assert lim[0] < v.max() < lim[1], v.max()
    assert lim[2] < wz.max() < lim[3], wz.max()


def test_imu_matches_trajectory_derivatives():
    """Gyro/accel of the model equal finite differences of the pose."""
    from mmsim.trajectory import G, rot_from_euler

    ss = np.random.SeedSequence([1, sum(map(ord, "office"))])
    rs = [np.random.default_rng(s) for s in ss.spawn(8)]
    build, design = SCENARIOS["office"]
    sc = build(rs[0]).finalize()
    dsg, mh, sway = design(sc, 4.0)
    tr = build_trajectory(dsg, sc, mh, sway, rng=rs[1])
    t = np.linspace(5, 40, 200)
    h = 1e-4
    g, a = tr.imu(t)
    R0, p0 = tr.pose(t - h)
    R1, p1 = tr.pose(t + h)
    Rm, pm = tr.pose(t)
    dR = np.einsum("nji,njk->nik", R0, R1)  # R0^T R1 ~ exp([w] 2h)
    w = np.stack([dR[:, 2, 1] - dR[:, 1, 2], dR[:, 0, 2] - dR[:, 2, 0], dR[:, 1, 0] - dR[:, 0, 1]], 1) / (4 * h)
    assert np.allclose(w, g, atol=1e-5)
    acc_w = (p1 - 2 * pm + p0) / h ** 2 + np.array([0, 0, G])
    assert np.allclose(np.einsum("nji,nj->ni", Rm, acc_w), a, atol=2e-3)
