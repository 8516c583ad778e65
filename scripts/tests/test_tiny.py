"""Checks on the committed tiny scenario (testdata/tiny)."""

import hashlib
import json
from pathlib import Path

import numpy as np
import pytest

from mmsim import readback as rb
from mmsim.checks import map_sharpness

G = 9.80665


def _meta(d):
    return json.loads((d / "meta.json").read_text())


def _all(d, fmt):
    name = d.name
    p = {"ros1": d / f"{name}.bag", "ros2": d / f"{name}_ros2", "mcap": d / f"{name}.mcap",
         "db3": d / f"{name}_ros2_sqlite3"}[fmt]
    return list(rb.iter_raw(p))


def _ros1mcap(d):
    from mcap.reader import make_reader

    out = []
    with open(d / f"{d.name}_ros1.mcap", "rb") as f:
        r = make_reader(f)
        for schema, ch, msg in r.iter_messages(log_time_order=True):
            out.append((ch.topic, schema.name, msg.log_time, bytes(msg.data), True))
    return out


def _decode(topic, raw, r1):
    if topic == "/velodyne_points" or topic == "/livox/points":
        m = rb.decode_pointcloud2(raw, r1)
        return m["header"]["stamp_ns"], m["points"].tobytes()
    if topic == "/livox/lidar":
        m = rb.decode_custom(raw, r1)
        p = m["points"]
        return m["header"]["stamp_ns"], (m["timebase"], m["point_num"],
                                         tuple(p[k].tobytes() for k in p.dtype.names))
    m = rb.decode_imu(raw, r1)
    return m["header"]["stamp_ns"], (m["angular_velocity"], m["linear_acceleration"], m["orientation"])


@pytest.fixture(scope="module")
def msgs(tiny_dir):
    # The bare MCAP holds the whole sequence; the other formats may hold a prefix (meta "head").
    return _all(tiny_dir, "mcap")


def test_counts_and_rates(tiny_dir, msgs):
    meta = _meta(tiny_dir)
    counts = {}
    stamps = {}
    for topic, ty, log_ns, raw, r1 in msgs:
        counts[topic] = counts.get(topic, 0) + 1
        stamps.setdefault(topic, []).append(_decode(topic, raw, r1)[0])
    assert counts == meta["counts"]
    imu = np.diff(np.array(stamps["/livox/imu"]))
    assert np.all(imu == 5_000_000)
    lv = np.diff(np.array(stamps["/livox/lidar"]))
    assert np.all(lv == 100_000_000)
    vl = np.diff(np.array(stamps["/velodyne_points"]))
    assert np.all(np.abs(vl - 100_000_000) <= 1)
    dur = meta["duration_s"]
    assert counts["/livox/imu"] == pytest.approx(200 * dur, abs=2)
    assert counts["/velodyne_points"] == pytest.approx(10 * dur, abs=2)


def test_log_time_order_and_latency(msgs):
    logs = [m[2] for m in msgs]
    assert logs == sorted(logs)
    for topic, ty, log_ns, raw, r1 in msgs[:400]:
        st = _decode(topic, raw, r1)[0]
        assert log_ns >= st  # receive time is never before the stamp (offsets are 0 here)


def test_velodyne_layout(msgs):
    n = 0
    for topic, ty, log_ns, raw, r1 in msgs:
        if topic != "/velodyne_points":
            continue
        m = rb.decode_pointcloud2(raw, r1)
        assert m["header"]["frame_id"] == "velodyne"
        assert [(f[0], f[1], f[2], f[3]) for f in m["fields"]] == [
            ("x", 0, 7, 1), ("y", 4, 7, 1), ("z", 8, 7, 1), ("intensity", 12, 7, 1), ("ring", 16, 4, 1),
            ("time", 18, 7, 1)]
        assert m["point_step"] == 22 and m["height"] == 1 and m["row_step"] == 22 * m["width"]
        assert m["is_dense"] and not m["is_bigendian"]
        p = m["points"]
        t = p["time"]
        assert t.min() >= -0.1 - 1e-6 and t.max() <= 0.0015
        assert (t < 0).mean() > 0.95
        assert set(np.unique(p["ring"])) <= set(range(16)) and len(np.unique(p["ring"])) == 16
        r = np.sqrt(p["x"].astype(float) ** 2 + p["y"] ** 2 + p["z"] ** 2)
        assert r.min() >= 0.5 - 1e-3 and r.max() <= 100.0 + 0.2
        assert 0 <= p["intensity"].min() and p["intensity"].max() <= 255
        n += 1
    assert n > 10


def test_livox_layout(tiny_dir, msgs):
    meta = _meta(tiny_dir)
    n = 0
    for topic, ty, log_ns, raw, r1 in msgs:
        if topic != "/livox/lidar":
            continue
        m = rb.decode_custom(raw, r1)
        p = m["points"]
        assert m["header"]["stamp_ns"] == m["timebase"]
        assert m["header"]["frame_id"] == "livox_frame"
        assert m["point_num"] == len(p) == meta["livox"]["points_per_msg"]
        ot = p["offset_time"].astype(np.int64)
        assert np.all(np.diff(ot) > 0) and ot[0] == 0 and ot[-1] < 100_000_000
        assert set(np.unique(p["line"])) == set(range(6))
        zero = (p["x"] == 0) & (p["y"] == 0) & (p["z"] == 0)
        assert np.all(p["reflectivity"][zero] == 0)
        assert (~zero).mean() > 0.5
        n += 1
    assert n > 10


def test_imu_static_and_units(tiny_dir, msgs):
    meta = _meta(tiny_dir)
    t0 = None
    acc, gyr = [], []
    for topic, ty, log_ns, raw, r1 in msgs:
        if topic != "/livox/imu":
            continue
        m = rb.decode_imu(raw, r1)
        assert m["orientation"] == (0.0, 0.0, 0.0, 0.0)
        assert not any(m["orientation_covariance"]) and not any(m["angular_velocity_covariance"])
        assert not any(m["linear_acceleration_covariance"])
        assert m["header"]["frame_id"] == "livox_frame"
        t = m["header"]["stamp_ns"]
        t0 = t if t0 is None else t0
        if t - t0 < (meta["static_start_s"] - 0.1) * 1e9:
            acc.append(m["linear_acceleration"])
            gyr.append(m["angular_velocity"])
    acc = np.array(acc)
    gyr = np.array(gyr)
    assert len(acc) >= 250
    assert np.linalg.norm(acc.mean(0)) == pytest.approx(1.0, abs=0.06)  # in g
    # static gyro mean = turn-on bias (+ tiny random walk), white noise averages out
    assert np.allclose(gyr.mean(0), meta["imu"]["bias_gyro_start"], atol=1.5e-3)
    wn = meta["imu"]["white_noise_per_sample"]["gyro"]
    assert gyr.std(0) == pytest.approx([wn] * 3, rel=0.25)


def test_formats_identical(tiny_dir, msgs):
    ref = [(t, lg, _decode(t, raw, r1)) for t, ty, lg, raw, r1 in msgs]
    others = {f: _all(tiny_dir, f) for f in ("ros1", "ros2", "db3")
              if (tiny_dir / {"ros2": f"{tiny_dir.name}_ros2", "ros1": f"{tiny_dir.name}.bag",
                              "db3": f"{tiny_dir.name}_ros2_sqlite3"}[f]).exists()}
    if (tiny_dir / f"{tiny_dir.name}_ros1.mcap").exists():
        others["ros1mcap"] = _ros1mcap(tiny_dir)
    assert {"ros1", "ros2"} <= set(others)
    head = _meta(tiny_dir).get("head") or {"formats": []}
    for f, lst in others.items():
        got = [(t, lg, _decode(t, raw, r1)) for t, ty, lg, raw, r1 in lst]
        if f in head["formats"]:  # a prefix of the same stream
            assert len(got) == sum(head["counts"].values()) and len(got) > 50, f
        else:
            assert len(got) == len(ref), f
        for a, b in zip(ref, got):
            assert a[0] == b[0] and a[1] == b[1], f
            assert repr(a[2]) == repr(b[2]), f


def test_rosbags_deserialisation_matches(tiny_dir):
    """rosbags' own deserialiser gives the same values as the numpy decoders."""
    for fmt, path in (("ros1", tiny_dir / f"{tiny_dir.name}.bag"), ("ros2", tiny_dir / f"{tiny_dir.name}_ros2")):
        with rb.open_reader(path) as reader:
            seen = set()
            for c, ts, raw in reader.messages():
                if c.topic in seen:
                    continue
                seen.add(c.topic)
                msg = reader.deserialize(raw, c.msgtype)
                r1 = fmt == "ros1"
                if c.topic == "/livox/lidar":
                    m = rb.decode_custom(bytes(raw), r1)
                    assert msg.timebase == m["timebase"] and msg.point_num == m["point_num"]
                    for k in (0, len(msg.points) // 2, len(msg.points) - 1):
                        p, q = msg.points[k], m["points"][k]
                        assert (p.offset_time, p.reflectivity, p.tag, p.line) == (
                            q["offset_time"], q["reflectivity"], q["tag"], q["line"])
                        assert np.float32(p.x) == q["x"] and np.float32(p.z) == q["z"]
                elif c.topic == "/velodyne_points":
                    m = rb.decode_pointcloud2(bytes(raw), r1)
                    assert msg.width == m["width"] and bytes(msg.data) == m["points"].tobytes()
                    assert [f.name for f in msg.fields] == ["x", "y", "z", "intensity", "ring", "time"]
                else:
                    m = rb.decode_imu(bytes(raw), r1)
                    assert msg.linear_acceleration.z == m["linear_acceleration"][2]
                    assert msg.orientation.w == 0.0
            assert len(seen) == 3


def test_expected_values(tiny_dir):
    exp = json.loads((tiny_dir / "expected_values.json").read_text())
    from mmsim.expected import expected_values

    got = expected_values(tiny_dir)
    assert json.dumps(got, sort_keys=True) == json.dumps(exp, sort_keys=True)


def test_map_sharp_tiny(tiny_dir):
    meta = _meta(tiny_dir)
    res = map_sharpness(tiny_dir, variants=("true", "header"), sub=1, min_rate_deg=30.0, fmt="mcap")
    sv, sl = meta["velodyne"]["range_sigma"], meta["livox"]["range_sigma"]
    print(json.dumps(res))
    assert res["true"]["velodyne"]["mean_abs"] < 1.5 * sv
    assert res["true"]["livox"]["mean_abs"] < 1.5 * sl
    assert res["true"]["velodyne"]["n"] > 2000 and res["true"]["livox"]["n"] > 2000
    # negative control: ignoring per-point times (header stamp for every point) breaks it
    assert res["header"]["velodyne"]["mean_abs"] > 1.5 * sv
    assert res["header"]["livox"]["mean_abs"] > 1.5 * sl


def test_returns_to_start(tiny_dir):
    t, p, q = rb.load_tum(tiny_dir / "gt.tum")
    assert np.allclose(p[0], p[-1], atol=1e-6)
    assert abs(abs(np.dot(q[0], q[-1])) - 1) < 1e-9
    meta = _meta(tiny_dir)
    n_static = int(meta["static_start_s"] * 200) - 2
    assert np.all(p[:n_static] == p[0]) and np.all(q[:n_static] == q[0])
    v = np.linalg.norm(np.diff(p, axis=0), axis=1) * 200
    assert v.max() > 0.8  # it really moves


def test_deterministic_regeneration(tiny_dir, tmp_path):
    """Same config + seed -> byte-identical ROS 1 bag and ground truth."""
    from mmsim.sim import Config, run

    meta = _meta(tiny_dir)
    c = dict(meta["config"])
    c["out"] = str(tmp_path)
    c["formats"] = ("ros1",)
    c["quiet"] = True
    run(Config(**c))
    new = tmp_path / tiny_dir.name
    for f in (f"{tiny_dir.name}.bag", "gt.tum", "rig.toml", "gt_bias.csv"):
        a = hashlib.sha256((tiny_dir / f).read_bytes()).hexdigest()
        b = hashlib.sha256((new / f).read_bytes()).hexdigest()
        assert a == b, f
