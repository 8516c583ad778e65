"""expected_values.json for the committed tiny set: exact decoded values of a few
messages per topic and the message counts of every file, for the Rust reader tests.

Floats are written as JSON numbers of the exact float32/float64 value (a float32
widened to float64 is exact, and JSON/Python repr round-trips float64).
"""

from __future__ import annotations

import json
from pathlib import Path

from . import readback as rb


def _pt(p):
    return {k: (int(p[k]) if p.dtype[k].kind in "ui" else float(p[k])) for k in p.dtype.names}


def _stamp(ns):
    return {"sec": int(ns // 1_000_000_000), "nanosec": int(ns % 1_000_000_000), "ns": int(ns)}


def _files(d: Path):
    n = d.name
    cand = {"ros1_bag": d / f"{n}.bag", "ros2_mcap_dir": d / f"{n}_ros2", "bare_mcap": d / f"{n}.mcap",
            "ros2_sqlite3_dir": d / f"{n}_ros2_sqlite3", "ros1_mcap": d / f"{n}_ros1.mcap"}
    return {k: v for k, v in cand.items() if v.exists()}


def _iter(key, path):
    if key == "ros1_mcap":
        from mcap.reader import make_reader

        with open(path, "rb") as f:
            for schema, ch, msg in make_reader(f).iter_messages(log_time_order=True):
                yield ch.topic, schema.name, msg.log_time, bytes(msg.data), True
    else:
        yield from rb.iter_raw(path)


def expected_values(d):
    d = Path(d)
    meta = json.loads((d / "meta.json").read_text())
    files = {}
    first = {}
    for key, path in _files(d).items():
        counts = {}
        types = {}
        first_log = {}
        for topic, ty, log_ns, raw, r1 in _iter(key, path):
            counts[topic] = counts.get(topic, 0) + 1
            types[topic] = ty
            first_log.setdefault(topic, int(log_ns))
            if key == "ros1_bag":
                first.setdefault(topic, [])
                lim = 5 if topic == "/livox/imu" else 1
                if len(first[topic]) < lim:
                    first[topic].append((log_ns, raw, r1))
        files[key] = dict(path=str(path.relative_to(d)), counts=counts, msgtypes=types,
                          first_log_time_ns=first_log,
                          encoding="ros1" if key in ("ros1_bag", "ros1_mcap") else "cdr",
                          complete=not (meta.get("head") and key_to_fmt(key) in meta["head"]["formats"]))
    out = {"scenario": meta["name"], "seed": meta["seed"], "epoch_ns_of_t0": meta["epoch_ns_of_t0"],
           "files": files}
    log_ns, raw, r1 = first["/velodyne_points"][0]
    m = rb.decode_pointcloud2(raw, r1)
    p = m["points"]
    out["first_velodyne_points"] = dict(
        log_time_ns=int(log_ns), stamp=_stamp(m["header"]["stamp_ns"]), frame_id=m["header"]["frame_id"],
        seq=m["header"].get("seq"), height=m["height"], width=m["width"], point_step=m["point_step"],
        row_step=m["row_step"], is_dense=m["is_dense"], is_bigendian=m["is_bigendian"],
        fields=[dict(name=f[0], offset=f[1], datatype=f[2], count=f[3]) for f in m["fields"]],
        first5=[_pt(p[i]) for i in range(5)], last5=[_pt(p[i]) for i in range(len(p) - 5, len(p))],
        time_min=float(p["time"].min()), time_max=float(p["time"].max()))
    log_ns, raw, r1 = first["/livox/lidar"][0]
    m = rb.decode_custom(raw, r1)
    p = m["points"]
    out["first_livox_lidar"] = dict(
        log_time_ns=int(log_ns), stamp=_stamp(m["header"]["stamp_ns"]), frame_id=m["header"]["frame_id"],
        seq=m["header"].get("seq"), timebase=int(m["timebase"]), point_num=int(m["point_num"]),
        lidar_id=int(m["lidar_id"]), first5=[_pt(p[i]) for i in range(5)],
        last5=[_pt(p[i]) for i in range(len(p) - 5, len(p))],
        n_zero_points=int(((p["x"] == 0) & (p["y"] == 0) & (p["z"] == 0)).sum()))
    imus = []
    for log_ns, raw, r1 in first["/livox/imu"]:
        m = rb.decode_imu(raw, r1)
        imus.append(dict(log_time_ns=int(log_ns), stamp=_stamp(m["header"]["stamp_ns"]),
                         frame_id=m["header"]["frame_id"], seq=m["header"].get("seq"),
                         angular_velocity=list(m["angular_velocity"]),
                         linear_acceleration=list(m["linear_acceleration"]),
                         orientation=list(m["orientation"])))
    out["first5_livox_imu"] = imus
    if "/livox/points" in first:
        log_ns, raw, r1 = first["/livox/points"][0]
        m = rb.decode_pointcloud2(raw, r1)
        p = m["points"]
        out["first_livox_points"] = dict(
            log_time_ns=int(log_ns), stamp=_stamp(m["header"]["stamp_ns"]), width=m["width"],
            point_step=m["point_step"],
            fields=[dict(name=f[0], offset=f[1], datatype=f[2], count=f[3]) for f in m["fields"]],
            first5=[_pt(p[i]) for i in range(5)], last5=[_pt(p[i]) for i in range(len(p) - 5, len(p))])
    return out


def key_to_fmt(key):
    return {"ros1_bag": "ros1", "ros2_mcap_dir": "ros2", "bare_mcap": "mcap", "ros2_sqlite3_dir": "db3",
            "ros1_mcap": "ros1mcap"}[key]


def main(argv=None):
    import sys

    d = Path((argv or sys.argv[1:])[0])
    (d / "expected_values.json").write_text(json.dumps(expected_values(d), indent=1, sort_keys=True) + "\n")
    print(d / "expected_values.json")


if __name__ == "__main__":
    main()
