"""Independent readers check the files mmslam writes.

The samples are written by the Rust test `write_samples_for_python` (tests/output_writers.rs)
into a temporary directory; then laspy reads the LAS/LAZ, plyfile the PLY and evo the TUM files.
Point counts, attributes and coordinates must survive to the declared scale, evo must read our
TUM without warnings, and evo's APE must equal `mmslam eval`'s.

Run: `pytest scripts/tests` (needs cargo and the packages in scripts/requirements-test.txt).
"""

import csv
import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import laspy
import numpy as np
import plyfile
import pytest

REPO = Path(__file__).resolve().parents[2]
N_POINTS = 20_000
LAS_SCALE = 0.001


def _cargo(*args, env=None):
    return subprocess.run(
        ["cargo", *args], cwd=REPO, env=env, check=True, capture_output=True, text=True
    )


@pytest.fixture(scope="module")
def samples(tmp_path_factory):
    out = tmp_path_factory.mktemp("mmslam_samples")
    env = dict(os.environ, MMSLAM_SAMPLES_OUT=str(out))
    _cargo(
        # --workspace: the same feature set as `cargo test --release --workspace`, so the
        # build scripts/test.sh just made is reused instead of rebuilding the library.
        "test", "--release", "-q", "--workspace", "--test", "output_writers",
        "write_samples_for_python", env=env,
    )
    return out


@pytest.fixture(scope="module")
def truth(samples):
    with open(samples / "map_truth.csv") as f:
        rows = list(csv.DictReader(f))
    cols = {k: np.array([float(r[k]) for r in rows]) for k in rows[0]}
    assert len(rows) == N_POINTS
    return cols


def _evo_tool(name):
    """The evo entry point installed beside this interpreter (or on PATH)."""
    local = Path(sys.executable).parent / name
    return str(local) if local.exists() else shutil.which(name)


def _mmslam(*args):
    exe = os.environ.get("MMSLAM_BIN")
    if exe:
        cmd = [exe, *args]
    else:
        cmd = ["cargo", "run", "--release", "-q", "-p", "mmslam-cli", "--", *args]  # slower
    return subprocess.run(cmd, cwd=REPO, check=True, capture_output=True, text=True)


@pytest.mark.parametrize("name", ["map.las", "map.laz"])
def test_las_laz_read_by_laspy(samples, truth, name):
    las = laspy.read(samples / name)
    assert las.header.point_count == N_POINTS
    assert las.header.version.major == 1 and las.header.version.minor == 4
    assert las.header.point_format.id == 6
    assert np.allclose(las.header.scales, [LAS_SCALE] * 3)
    assert str(las.header.creation_date) == "2024-01-01"
    for axis in "xyz":
        err = np.abs(np.asarray(las[axis]) - truth[axis]).max()
        assert err <= LAS_SCALE / 2 + 1e-9, f"{name} {axis}: {err}"
    assert np.array_equal(np.asarray(las.intensity), truth["intensity"].astype(np.uint16))
    # gps_time holds the recording-clock seconds unchanged.
    assert np.array_equal(np.asarray(las.gps_time), truth["time_s"])
    assert np.array_equal(np.asarray(las.point_source_id), truth["sensor"].astype(np.uint16))
    assert np.all(np.asarray(las.return_number) == 1)


def test_las_and_laz_hold_the_same_points(samples):
    a, b = laspy.read(samples / "map.las"), laspy.read(samples / "map.laz")
    for dim in ("X", "Y", "Z", "intensity", "gps_time", "point_source_id"):
        assert np.array_equal(np.asarray(a[dim]), np.asarray(b[dim])), dim


def test_ply_read_by_plyfile(samples, truth):
    ply = plyfile.PlyData.read(str(samples / "map.ply"))
    assert ply.text is False and ply.byte_order == "<"
    v = ply["vertex"]
    assert v.count == N_POINTS
    types = {p.name: p.val_dtype for p in v.properties}
    assert types == {
        "x": "f8", "y": "f8", "z": "f8", "intensity": "f4", "time": "f8", "sensor": "u1",
    }
    for axis in "xyz":
        assert np.array_equal(v[axis], truth[axis]), axis
    assert np.array_equal(v["intensity"], truth["intensity"].astype(np.float32))
    assert np.array_equal(v["time"], truth["time_s"])
    assert np.array_equal(v["sensor"], truth["sensor"].astype(np.uint8))


def test_tum_read_by_evo_without_warnings(samples):
    from evo.tools import file_interface

    traj = file_interface.read_tum_trajectory_file(str(samples / "traj.tum"))
    assert traj.num_poses == 500
    assert traj.timestamps[0] == pytest.approx(1700000000.123456789, abs=1e-6)
    assert np.all(np.diff(traj.timestamps) > 0)

    evo_ape = _evo_tool("evo_ape")
    assert evo_ape, "evo_ape not installed"
    res = subprocess.run(
        [evo_ape, "tum", "traj.tum", "est.tum", "-a"],
        cwd=samples, capture_output=True, text=True,
    )
    out = res.stdout + res.stderr
    assert res.returncode == 0, out
    assert "warn" not in out.lower(), out
    evo_rmse = float(re.search(r"rmse\s+([0-9.eE+-]+)", res.stdout).group(1))

    ours = json.loads(_mmslam("eval", "--gt", str(samples / "traj.tum"),
                              str(samples / "est.tum"), "--json").stdout)
    rmse = ours["results"][0]["ape.trans.rmse"]
    # evo prints 6 decimals.
    assert rmse == pytest.approx(evo_rmse, abs=6e-7)
    assert 0.005 < rmse < 0.01
