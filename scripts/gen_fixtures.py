#!/usr/bin/env python3
"""Write the small reader fixtures in testdata/fixtures/ and expected.json.

Every container gets the same messages (the ROS 1 flavour with Header.seq where it applies):
  /velodyne_points  sensor_msgs/PointCloud2  VLP-16 XYZIRT (point_step 22, `time` f32 relative, negative)
  /velodyne_old     sensor_msgs/PointCloud2  old XYZIR layout (point_step 32, no time field)
  /livox/lidar      livox_ros_driver(2) CustomMsg (timebase + offset_time ns)
  /livox/points     sensor_msgs/PointCloud2  Livox layout (tag/line u8, `timestamp` f64 absolute ns)
  /hesai/points     sensor_msgs/PointCloud2  Hesai layout (ring u16, `timestamp` f64 absolute s)
  /special/cloud    sensor_msgs/PointCloud2  big-endian, f64 xyz, organized 4x8 with padded rows,
                                             NaN points, Ouster-like `t` u32 ns relative, u8 ring
  /livox/imu        sensor_msgs/Imu          accel in g; one message is written out of log-time order

Containers: ROS 1 bag (none / bz2 / lz4 chunks, small chunks so there are several), ROS 2 sqlite3
(plain, per-file zstd, per-message zstd), ROS 2 MCAP, and ROS 1-encoded MCAP written with the
Python `mcap` writer (zstd and lz4 chunks; rosbags cannot write ros1 MCAP).

expected.json holds (floats as IEEE-754 bit patterns, f32 for points, f64 for IMU) every field of every point as written, the absolute point time the reader
must produce (rules in docs/formats.md), and the message order (log time, then write order).
Run: .venv/bin/python scripts/gen_fixtures.py   (needs rosbags==0.11.9, numpy, mcap)
"""
import json
import math
import shutil
from pathlib import Path

import numpy as np
from mcap.writer import CompressionType, Writer as McapWriter
from rosbags.rosbag1 import Writer as Ros1Writer
from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin, Writer as Ros2Writer
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

OUT = Path(__file__).resolve().parent.parent / "testdata" / "fixtures"
RNG = np.random.default_rng(20240601)
T0 = 1_700_000_000_000_000_000  # ns

LIVOX_POINT = """uint32 offset_time
float32 x
float32 y
float32 z
uint8 reflectivity
uint8 tag
uint8 line
"""
LIVOX_MSG = """std_msgs/Header header
uint64 timebase
uint32 point_num
uint8 lidar_id
uint8[3] rsvd
CustomPoint[] points
"""

F32, F64, U8, U16, U32 = 7, 8, 2, 4, 6
NP = {2: "u1", 4: "u2", 6: "u4", 7: "f4", 8: "f8"}


def rust_round(x):
    """Round half away from zero, like Rust's f64::round."""
    return int(math.copysign(math.floor(abs(x) + 0.5), x))


def stores():
    ros1 = get_typestore(Stores.ROS1_NOETIC)
    ros1.register(get_types_from_msg(LIVOX_POINT, "livox_ros_driver/msg/CustomPoint"))
    ros1.register(get_types_from_msg(LIVOX_MSG.replace("CustomPoint", "livox_ros_driver/CustomPoint"),
                                     "livox_ros_driver/msg/CustomMsg"))
    ros2 = get_typestore(Stores.ROS2_HUMBLE)
    ros2.register(get_types_from_msg(LIVOX_POINT, "livox_ros_driver2/msg/CustomPoint"))
    ros2.register(get_types_from_msg(LIVOX_MSG.replace("CustomPoint", "livox_ros_driver2/CustomPoint"),
                                     "livox_ros_driver2/msg/CustomMsg"))
    return ros1, ros2


def header(store, stamp_ns, frame, ros1):
    t = store.types["builtin_interfaces/msg/Time"](sec=stamp_ns // 10**9, nanosec=stamp_ns % 10**9)
    h = store.types["std_msgs/msg/Header"]
    return h(seq=7, stamp=t, frame_id=frame) if ros1 else h(stamp=t, frame_id=frame)


def cloud_bytes(fields, cols, height, width, row_pad, big_endian):
    """Pack `cols` (name -> array of height*width) into PointCloud2 data."""
    step = max(off + np.dtype(NP[dt]).itemsize for _, off, dt in fields)
    step = (step + 3) // 4 * 4 if any(n == "pad" for n, _, _ in fields) else step
    row_step = step * width + row_pad
    data = np.zeros(row_step * height, dtype=np.uint8)
    order = ">" if big_endian else "<"
    for name, off, dt in fields:
        if name == "pad":
            continue
        vals = np.asarray(cols[name]).astype(order + NP[dt])
        raw = vals.view(np.uint8).reshape(height * width, -1)
        for i in range(height * width):
            r, c = divmod(i, width)
            s = r * row_step + c * step + off
            data[s:s + raw.shape[1]] = raw[i]
    return data, step, row_step


def make_clouds():
    """Returns {topic: [spec dict per message]} with point columns and expected values."""
    out = {}
    n = 64
    specs = []
    for k in range(3):
        stamp = T0 + k * 100_000_000 + 123
        time = -np.linspace(0.1, 0.0, n, dtype=np.float32) + np.float32(k * 1e-4)
        cols = dict(x=RNG.uniform(-50, 50, n).astype(np.float32), y=RNG.uniform(-50, 50, n).astype(np.float32),
                    z=RNG.uniform(-2, 5, n).astype(np.float32), intensity=RNG.integers(0, 256, n).astype(np.float32),
                    ring=RNG.integers(0, 16, n).astype(np.uint16), time=time)
        fields = [("x", 0, F32), ("y", 4, F32), ("z", 8, F32), ("intensity", 12, F32), ("ring", 16, U16), ("time", 18, F32)]
        t = [stamp + rust_round(float(v) * 1e9) for v in cols["time"]]
        specs.append(dict(stamp=stamp, fields=fields, cols=cols, h=1, w=n, pad=0, be=False, t=t,
                          inten="intensity", ring="ring", src="relative_seconds"))
    out["/velodyne_points"] = specs
    specs = []
    for k in range(2):
        stamp = T0 + k * 100_000_000 + 50_000_000
        cols = dict(x=RNG.uniform(-30, 30, n).astype(np.float32), y=RNG.uniform(-30, 30, n).astype(np.float32),
                    z=RNG.uniform(-2, 5, n).astype(np.float32), intensity=RNG.integers(0, 256, n).astype(np.float32),
                    ring=RNG.integers(0, 16, n).astype(np.uint16))
        fields = [("x", 0, F32), ("y", 4, F32), ("z", 8, F32), ("pad", 12, F32), ("intensity", 16, F32), ("ring", 20, U16), ("pad", 28, F32)]
        specs.append(dict(stamp=stamp, fields=fields, cols=cols, h=1, w=n, pad=0, be=False, t=[stamp] * n,
                          inten="intensity", ring="ring", src="header_stamp"))
    out["/velodyne_old"] = specs
    specs = []
    for k in range(2):
        stamp = T0 + k * 100_000_000 + 20_000_000
        ts_ns = stamp + np.sort(RNG.integers(0, 100_000_000, n))
        ts_f = ts_ns.astype(np.float64)
        cols = dict(x=RNG.uniform(1, 80, n).astype(np.float32), y=RNG.uniform(-20, 20, n).astype(np.float32),
                    z=RNG.uniform(-5, 5, n).astype(np.float32), intensity=RNG.integers(0, 256, n).astype(np.float32),
                    tag=RNG.integers(0, 64, n).astype(np.uint8), line=RNG.integers(0, 6, n).astype(np.uint8), timestamp=ts_f)
        fields = [("x", 0, F32), ("y", 4, F32), ("z", 8, F32), ("intensity", 12, F32), ("tag", 16, U8), ("line", 17, U8), ("timestamp", 18, F64)]
        specs.append(dict(stamp=stamp, fields=fields, cols=cols, h=1, w=n, pad=0, be=False,
                          t=[rust_round(float(v)) for v in ts_f], inten="intensity", ring="line", src="absolute_nanos"))
    out["/livox/points"] = specs
    specs = []
    for k in range(2):
        stamp = T0 + k * 100_000_000 + 30_000_000
        secs = (stamp + np.sort(RNG.integers(0, 100_000_000, n))) / 1e9
        cols = dict(x=RNG.uniform(-60, 60, n).astype(np.float32), y=RNG.uniform(-60, 60, n).astype(np.float32),
                    z=RNG.uniform(-3, 8, n).astype(np.float32), intensity=RNG.integers(0, 256, n).astype(np.float32),
                    timestamp=secs.astype(np.float64), ring=RNG.integers(0, 64, n).astype(np.uint16))
        fields = [("x", 0, F32), ("y", 4, F32), ("z", 8, F32), ("intensity", 16, F32), ("timestamp", 24, F64), ("ring", 32, U16)]
        t = []
        for v in cols["timestamp"]:
            whole = math.floor(float(v))
            t.append(whole * 10**9 + rust_round((float(v) - whole) * 1e9))
        specs.append(dict(stamp=stamp, fields=fields, cols=cols, h=1, w=n, pad=0, be=False, t=t,
                          inten="intensity", ring="ring", src="absolute_seconds"))
    out["/hesai/points"] = specs
    h, w = 4, 8
    m = h * w
    stamp = T0 + 60_000_000
    cols = dict(x=RNG.uniform(-10, 10, m), y=RNG.uniform(-10, 10, m), z=RNG.uniform(-1, 1, m),
                intensity=RNG.integers(0, 4000, m).astype(np.uint16), ring=np.repeat(np.arange(h), w).astype(np.uint8),
                t=(np.tile(np.arange(w), h) * 12_500_000).astype(np.uint32))
    for i in (3, 10, 11, 30):
        cols["x"][i] = np.nan
    fields = [("x", 0, F64), ("y", 8, F64), ("z", 16, F64), ("intensity", 24, U16), ("ring", 26, U8), ("t", 28, U32)]
    keep = [i for i in range(m) if not math.isnan(cols["x"][i])]
    out["/special/cloud"] = [dict(stamp=stamp, fields=fields, cols=cols, h=h, w=w, pad=8, be=True,
                                  t=[stamp + int(cols["t"][i]) for i in range(m)], inten="intensity", ring="ring",
                                  src="relative_nanos", keep=keep)]
    return out


def make_livox():
    msgs = []
    n = 40
    for k in range(2):
        stamp = T0 + k * 100_000_000 + 10_000_000
        pts = dict(offset_time=np.sort(RNG.integers(0, 100_000_000, n)).astype(np.uint32),
                   x=RNG.uniform(1, 90, n).astype(np.float32), y=RNG.uniform(-20, 20, n).astype(np.float32),
                   z=RNG.uniform(-5, 5, n).astype(np.float32), reflectivity=RNG.integers(0, 256, n).astype(np.uint8),
                   tag=RNG.integers(0, 48, n).astype(np.uint8), line=RNG.integers(0, 6, n).astype(np.uint8))
        msgs.append(dict(stamp=stamp, timebase=stamp, pts=pts))
    return msgs


def make_imu():
    out = []
    for k in range(20):
        stamp = T0 + k * 5_000_000 + 1_000
        out.append(dict(stamp=stamp, gyro=[float(v) for v in RNG.normal(0, 0.01, 3)],
                        accel=[float(v) for v in RNG.normal(0, 0.01, 3) + np.array([0.0, 0.0, 1.0])]))
    return out


def pc2_msg(store, ros1, s):
    data, step, row_step = cloud_bytes(s["fields"], s["cols"], s["h"], s["w"], s["pad"], s["be"])
    pf = store.types["sensor_msgs/msg/PointField"]
    fields = [pf(name=nm, offset=off, datatype=dt, count=1) for nm, off, dt in s["fields"] if nm != "pad"]
    return store.types["sensor_msgs/msg/PointCloud2"](
        header=header(store, s["stamp"], "lidar", ros1), height=s["h"], width=s["w"], fields=fields,
        is_bigendian=s["be"], point_step=step, row_step=row_step, data=data, is_dense=False)


def livox_msg(store, ros1, s):
    pkg = "livox_ros_driver" if ros1 else "livox_ros_driver2"
    cp = store.types[f"{pkg}/msg/CustomPoint"]
    p = s["pts"]
    pts = [cp(offset_time=int(p["offset_time"][i]), x=float(p["x"][i]), y=float(p["y"][i]), z=float(p["z"][i]),
              reflectivity=int(p["reflectivity"][i]), tag=int(p["tag"][i]), line=int(p["line"][i]))
           for i in range(len(p["x"]))]
    return store.types[f"{pkg}/msg/CustomMsg"](
        header=header(store, s["stamp"], "livox_frame", ros1), timebase=s["timebase"], point_num=len(pts),
        lidar_id=0, rsvd=np.zeros(3, dtype=np.uint8), points=pts)


def imu_msg(store, ros1, s):
    v3 = store.types["geometry_msgs/msg/Vector3"]
    q = store.types["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=0.0)
    z9 = np.zeros(9, dtype=np.float64)
    return store.types["sensor_msgs/msg/Imu"](
        header=header(store, s["stamp"], "livox_frame", ros1), orientation=q, orientation_covariance=z9,
        angular_velocity=v3(*s["gyro"]), angular_velocity_covariance=z9,
        linear_acceleration=v3(*s["accel"]), linear_acceleration_covariance=z9)


def schedule(clouds, livox, imu):
    """(log_time, topic, kind, spec) in write order; IMU #5 is written late (out of order)."""
    items = []
    for topic, specs in clouds.items():
        items += [(s["stamp"] + 2_000_000, topic, "pc2", s) for s in specs]
    items += [(s["stamp"] + 2_000_000, "/livox/lidar", "livox", s) for s in livox]
    items += [(s["stamp"] + 500_000, "/livox/imu", "imu", s) for s in imu]
    items.sort(key=lambda it: (it[0], it[1]))
    late = next(i for i, it in enumerate(items) if it[2] == "imu" and it[3] is imu[5])
    items.append(items.pop(late))
    return items


def msgtype(kind, ros1):
    if kind == "livox":
        return "livox_ros_driver/msg/CustomMsg" if ros1 else "livox_ros_driver2/msg/CustomMsg"
    return {"pc2": "sensor_msgs/msg/PointCloud2", "imu": "sensor_msgs/msg/Imu"}[kind]


def build(store, ros1, kind, spec):
    return {"pc2": pc2_msg, "livox": livox_msg, "imu": imu_msg}[kind](store, ros1, spec)


def write_ros1(path, items, store, comp):
    path.unlink(missing_ok=True)
    w = Ros1Writer(path)
    if comp:
        w.set_compression(comp)
    w.chunk_threshold = 4096
    with w:
        conns = {}
        for log_time, topic, kind, spec in items:
            if topic not in conns:
                conns[topic] = w.add_connection(topic, msgtype(kind, True), typestore=store)
            w.write(conns[topic], log_time, store.serialize_ros1(build(store, True, kind, spec), msgtype(kind, True)))


def write_ros2(path, items, store, plugin, compression=None):
    shutil.rmtree(path, ignore_errors=True)
    w = Ros2Writer(path, version=8, storage_plugin=plugin)
    if compression:
        w.set_compression(compression, CompressionFormat.ZSTD)
    with w:
        conns = {}
        for log_time, topic, kind, spec in items:
            if topic not in conns:
                conns[topic] = w.add_connection(topic, msgtype(kind, False), typestore=store)
            w.write(conns[topic], log_time, store.serialize_cdr(build(store, False, kind, spec), msgtype(kind, False)))


def write_ros1_mcap(path, items, store, compression):
    with open(path, "wb") as f:
        w = McapWriter(f, chunk_size=4096, compression=compression)
        w.start(profile="ros1", library="mmslam-fixtures")
        chans = {}
        for log_time, topic, kind, spec in items:
            ty = msgtype(kind, True)
            if topic not in chans:
                text, _md5 = store.generate_msgdef(ty, ros_version=1)
                name = ty.replace("/msg/", "/")
                sid = w.register_schema(name=name, encoding="ros1msg", data=text.encode())
                chans[topic] = w.register_channel(topic=topic, message_encoding="ros1", schema_id=sid)
            data = store.serialize_ros1(build(store, True, kind, spec), ty)
            w.add_message(chans[topic], log_time=log_time, data=bytes(data), publish_time=log_time)
        w.finish()


def f(v):
    """An f32 value as its IEEE-754 bits (JSON float parsing is not always exact)."""
    return int(np.array([v], dtype=np.float32).view(np.uint32)[0])


def d(v):
    """An f64 value as its IEEE-754 bits."""
    return int(np.array([v], dtype=np.float64).view(np.uint64)[0])


def expected(items):
    order = sorted(range(len(items)), key=lambda i: (items[i][0], i))
    msgs = []
    for i in order:
        log_time, topic, kind, s = items[i]
        m = dict(topic=topic, log_time=log_time, stamp=s["stamp"])
        if kind == "pc2":
            keep = s.get("keep", list(range(s["h"] * s["w"])))
            c = s["cols"]
            m["time_source"] = s["src"]
            m["points"] = dict(x=[f(c["x"][j]) for j in keep], y=[f(c["y"][j]) for j in keep],
                               z=[f(c["z"][j]) for j in keep], intensity=[f(c[s["inten"]][j]) for j in keep],
                               ring=[int(c[s["ring"]][j]) for j in keep], t=[int(s["t"][j]) for j in keep])
        elif kind == "livox":
            p = s["pts"]
            m["time_source"] = "livox_offset"
            m["points"] = dict(x=[f(v) for v in p["x"]], y=[f(v) for v in p["y"]], z=[f(v) for v in p["z"]],
                               intensity=[f(v) for v in p["reflectivity"]], ring=[int(v) for v in p["line"]],
                               t=[int(s["timebase"] + int(o)) for o in p["offset_time"]])
        else:
            m["gyro"], m["accel"] = [d(v) for v in s["gyro"]], [d(v) for v in s["accel"]]
        msgs.append(m)
    return msgs


def mcap_records(buf):
    """(offset, opcode, body_offset, length) of the top-level MCAP records."""
    out, pos = [], 8
    while pos + 9 <= len(buf):
        op, ln = buf[pos], int.from_bytes(buf[pos + 1:pos + 9], "little")
        out.append((pos, op, pos + 9, ln))
        if op == 0x02:
            break
        pos += 9 + ln
    return out


def write_bad(ros1, ros2):
    """The bad-input corpus (testdata/bad/): each file is broken in one documented way."""
    bad = OUT.parent / "bad"
    shutil.rmtree(bad, ignore_errors=True)
    bad.mkdir()
    good = (OUT / "ros1_zstd.mcap").read_bytes()
    recs = mcap_records(good)
    chunk = next(r for r in recs if r[1] == 0x06)
    # chunk body: start u64, end u64, uncompressed_size u64, crc u32, compression str, records_len u64, records
    clen = int.from_bytes(good[chunk[2] + 28:chunk[2] + 32], "little")
    data_at = chunk[2] + 32 + clen + 8
    b = bytearray(good)
    for i in range(data_at + 20, data_at + 60):
        b[i] ^= 0x5A
    (bad / "corrupt_chunk.mcap").write_bytes(bytes(b))
    b = bytearray(good)
    b[chunk[2] + 16:chunk[2] + 24] = (1 << 40).to_bytes(8, "little")
    (bad / "absurd_chunk_size.mcap").write_bytes(bytes(b))
    third = recs[3]
    b = bytearray(good[:-8])
    b[third[0] + 1:third[0] + 9] = (1 << 62).to_bytes(8, "little")
    (bad / "absurd_record_length_no_footer.mcap").write_bytes(bytes(b))
    lz4 = (OUT / "ros1_lz4.bag").read_bytes()
    (bad / "wrong_compression.bag").write_bytes(lz4.replace(b"compression=lz4", b"compression=lz5", 1))
    bz2 = bytearray((OUT / "ros1_bz2.bag").read_bytes())
    at = bz2.index(b"compression=bz2")
    size_at = bz2.index(b"size=", at - 40) + 5
    bz2[size_at:size_at + 4] = (0xFFFFFFF0).to_bytes(4, "little")
    (bad / "absurd_chunk_size.bag").write_bytes(bytes(bz2))
    write_bad_messages(bad / "bad_messages.mcap", ros2)


def write_bad_messages(path, store):
    """Well-formed MCAP whose payloads are broken (CDR)."""
    clouds = make_clouds()
    short = pc2_msg(store, False, clouds["/velodyne_points"][0])
    short.data = short.data[:100]
    livox = livox_msg(store, False, make_livox()[0])
    livox.point_num = 41
    ty = "sensor_msgs/msg/PointCloud2"
    absurd = bytearray(store.serialize_cdr(pc2_msg(store, False, clouds["/velodyne_points"][1]), ty))
    absurd[32:36] = (0x7FFFFFFF).to_bytes(4, "little")
    imu = bytes(store.serialize_cdr(imu_msg(store, False, make_imu()[0]), "sensor_msgs/msg/Imu"))[:50]
    payloads = [
        ("/short_cloud", ty, bytes(store.serialize_cdr(short, ty))),
        ("/bad_livox", "livox_ros_driver2/msg/CustomMsg",
         bytes(store.serialize_cdr(livox, "livox_ros_driver2/msg/CustomMsg"))),
        ("/absurd_fields", ty, bytes(absurd)),
        ("/short_imu", "sensor_msgs/msg/Imu", imu),
    ]
    with open(path, "wb") as fh:
        w = McapWriter(fh, compression=CompressionType.NONE)
        w.start(profile="ros2", library="mmslam-fixtures")
        for k, (topic, ty, data) in enumerate(payloads):
            sid = w.register_schema(name=ty, encoding="ros2msg", data=b"")
            cid = w.register_channel(topic=topic, message_encoding="cdr", schema_id=sid)
            w.add_message(cid, log_time=T0 + k, data=data, publish_time=T0 + k)
        w.finish()


def main():
    OUT.mkdir(parents=True, exist_ok=True)
    ros1, ros2 = stores()
    items = schedule(make_clouds(), make_livox(), make_imu())
    c1 = Ros1Writer.CompressionFormat
    write_ros1(OUT / "ros1_none.bag", items, ros1, None)
    write_ros1(OUT / "ros1_bz2.bag", items, ros1, c1.BZ2)
    write_ros1(OUT / "ros1_lz4.bag", items, ros1, c1.LZ4)
    cm = CompressionMode
    write_ros2(OUT / "ros2_sqlite", items, ros2, StoragePlugin.SQLITE3)
    write_ros2(OUT / "ros2_sqlite_zstd_file", items, ros2, StoragePlugin.SQLITE3, cm.FILE)
    write_ros2(OUT / "ros2_sqlite_zstd_message", items, ros2, StoragePlugin.SQLITE3, cm.MESSAGE)
    write_ros2(OUT / "ros2_mcap", items, ros2, StoragePlugin.MCAP)
    write_ros1_mcap(OUT / "ros1_zstd.mcap", items, ros1, CompressionType.ZSTD)
    write_ros1_mcap(OUT / "ros1_lz4.mcap", items, ros1, CompressionType.LZ4)
    # testdata/bad/ (which starts with write_bad()) is written by scripts/make_bad_corpus.py.
    with open(OUT / "expected.json", "w") as fh:
        json.dump(dict(t0=T0, messages=expected(items)), fh, separators=(",", ":"))
    total = sum(p.stat().st_size for p in OUT.rglob("*") if p.is_file())
    print(f"wrote {OUT} ({total} bytes)")


if __name__ == "__main__":
    main()
