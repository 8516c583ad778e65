"""Message construction and bag writing (ROS 1 bag, ROS 2 bag, bare MCAP, ...).

PointCloud2 and Imu messages are built as `rosbags` message objects and
serialised by `rosbags` (ROS 1 and CDR).  `livox_ros_driver/CustomMsg` holds
24 000 `CustomPoint`s per message; serialising them one object at a time in
Python is far too slow, so its bytes are produced with numpy following the
exact ROS 1 / CDR rules, and `check_custom_roundtrip` verifies at start-up
(and the tests verify on the output) that `rosbags` decodes them to the same
values it would encode.
"""

from __future__ import annotations

import shutil
import struct
from pathlib import Path

import numpy as np
from rosbags.rosbag1 import Writer as Writer1
from rosbags.rosbag2 import StoragePlugin, Writer as Writer2
from rosbags.rosbag2.enums import CompressionFormat, CompressionMode
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

CUSTOM_POINT_MSG = """uint32 offset_time
float32 x
float32 y
float32 z
uint8 reflectivity
uint8 tag
uint8 line
"""

CUSTOM_MSG = """std_msgs/Header header
uint64 timebase
uint32 point_num
uint8 lidar_id
uint8[3] rsvd
CustomPoint[] points
"""

LIVOX_MSG = "livox_ros_driver/msg/CustomMsg"
LIVOX_PT = "livox_ros_driver/msg/CustomPoint"
PC2 = "sensor_msgs/msg/PointCloud2"
IMU = "sensor_msgs/msg/Imu"

VLP_DTYPE = np.dtype([("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("intensity", "<f4"),
                      ("ring", "<u2"), ("time", "<f4")])
assert VLP_DTYPE.itemsize == 22
# Livox PointCloud2 (livox_ros_driver2-style "PointXyzrtlt"): timestamp = absolute ns as float64
LIVOX_PC2_DTYPE = np.dtype([("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("intensity", "<f4"),
                            ("tag", "u1"), ("line", "u1"), ("timestamp", "<f8")])
assert LIVOX_PC2_DTYPE.itemsize == 26

CP_ROS1 = np.dtype([("offset_time", "<u4"), ("x", "<f4"), ("y", "<f4"), ("z", "<f4"),
                    ("reflectivity", "u1"), ("tag", "u1"), ("line", "u1")])
CP_CDR = np.dtype({"names": ["offset_time", "x", "y", "z", "reflectivity", "tag", "line"],
                   "formats": ["<u4", "<f4", "<f4", "<f4", "u1", "u1", "u1"],
                   "offsets": [0, 4, 8, 12, 16, 17, 18], "itemsize": 20})


def typestores():
    ts1 = get_typestore(Stores.ROS1_NOETIC)
    ts2 = get_typestore(Stores.ROS2_HUMBLE)
    add = {}
    add.update(get_types_from_msg(CUSTOM_POINT_MSG, LIVOX_PT))
    add.update(get_types_from_msg(CUSTOM_MSG, LIVOX_MSG))
    ts1.register(add)
    ts2.register(add)
    return ts1, ts2


def _fields(ts, layout):
    PF = ts.types["sensor_msgs/msg/PointField"]
    code = {"<f4": 7, "<u2": 4, "u1": 2, "<f8": 8, "<u4": 6}
    out = []
    for name in layout.names:
        dt, off = layout.fields[name]
        out.append(PF(name=name, offset=off, datatype=code[dt.str if dt.str != "|u1" else "u1"], count=1))
    return out


def _header(ts, ros1, stamp_ns, frame_id, seq):
    H = ts.types["std_msgs/msg/Header"]
    T = ts.types["builtin_interfaces/msg/Time"]
    st = T(sec=int(stamp_ns // 1_000_000_000), nanosec=int(stamp_ns % 1_000_000_000))
    if ros1:
        return H(seq=seq, stamp=st, frame_id=frame_id)
    return H(stamp=st, frame_id=frame_id)


class Serializer:
    def __init__(self):
        self.ts1, self.ts2 = typestores()
        self.f1_vlp = _fields(self.ts1, VLP_DTYPE)
        self.f2_vlp = _fields(self.ts2, VLP_DTYPE)
        self.f1_lpc = _fields(self.ts1, LIVOX_PC2_DTYPE)
        self.f2_lpc = _fields(self.ts2, LIVOX_PC2_DTYPE)

    # ---------------------------------------------------- PointCloud2
    def pointcloud2(self, arr, stamp_ns, frame_id, seq, which="vlp"):
        data = np.frombuffer(arr.tobytes(), np.uint8)
        out = {}
        for ros1, ts in ((True, self.ts1), (False, self.ts2)):
            f = (self.f1_vlp if ros1 else self.f2_vlp) if which == "vlp" else (
                self.f1_lpc if ros1 else self.f2_lpc)
            msg = ts.types[PC2](header=_header(ts, ros1, stamp_ns, frame_id, seq), height=1,
                                width=len(arr), fields=f, is_bigendian=False,
                                point_step=arr.dtype.itemsize, row_step=arr.dtype.itemsize * len(arr),
                                data=data, is_dense=True)
            if ros1:
                out["ros1"] = bytes(ts.serialize_ros1(msg, PC2))
            else:
                out["cdr"] = bytes(ts.serialize_cdr(msg, PC2))
        return out

    # ---------------------------------------------------- Imu
    def imu(self, stamp_ns, gyro, acc, frame_id, seq):
        out = {}
        for ros1, ts in ((True, self.ts1), (False, self.ts2)):
            Q = ts.types["geometry_msgs/msg/Quaternion"]
            V = ts.types["geometry_msgs/msg/Vector3"]
            z9 = np.zeros(9)
            msg = ts.types[IMU](
                header=_header(ts, ros1, stamp_ns, frame_id, seq),
                orientation=Q(x=0.0, y=0.0, z=0.0, w=0.0), orientation_covariance=z9,
                angular_velocity=V(x=float(gyro[0]), y=float(gyro[1]), z=float(gyro[2])),
                angular_velocity_covariance=z9,
                linear_acceleration=V(x=float(acc[0]), y=float(acc[1]), z=float(acc[2])),
                linear_acceleration_covariance=z9)
            if ros1:
                out["ros1"] = bytes(ts.serialize_ros1(msg, IMU))
            else:
                out["cdr"] = bytes(ts.serialize_cdr(msg, IMU))
        return out

    # ---------------------------------------------------- Livox CustomMsg
    @staticmethod
    def custom(stamp_ns, timebase_ns, pts, frame_id, seq, lidar_id=0):
        """pts: structured array with offset_time, x, y, z, reflectivity, tag, line."""
        n = len(pts)
        fid = frame_id.encode()
        # ROS 1: seq, sec, nsec, string, u64 timebase, u32 point_num, u8 id, u8[3], u32 n, 19 B each
        sec, nsec = int(stamp_ns // 1_000_000_000), int(stamp_ns % 1_000_000_000)
        h1 = struct.pack("<III", seq, sec, nsec) + struct.pack("<I", len(fid)) + fid
        b1 = h1 + struct.pack("<QIB3BI", timebase_ns, n, lidar_id, 0, 0, 0, n)
        a1 = np.empty(n, CP_ROS1)
        for k in CP_ROS1.names:
            a1[k] = pts[k]
        ros1 = b1 + a1.tobytes()
        # CDR (little endian): encapsulation 00 01 00 00; alignment relative to byte 4
        body = bytearray(struct.pack("<iI", sec, nsec))
        body += struct.pack("<I", len(fid) + 1) + fid + b"\x00"
        body += b"\x00" * ((-len(body)) % 8)
        body += struct.pack("<QIB3B", timebase_ns, n, lidar_id, 0, 0, 0)
        body += b"\x00" * ((-len(body)) % 4)
        body += struct.pack("<I", n)
        a2 = np.zeros(n, CP_CDR)
        for k in CP_CDR.names:
            a2[k] = pts[k]
        raw = a2.tobytes()
        if n:
            raw = raw[:-1]  # no padding after the last element
        cdr = b"\x00\x01\x00\x00" + bytes(body) + raw
        return {"ros1": ros1, "cdr": cdr}

    def check_custom_roundtrip(self):
        """Encode a small CustomMsg with rosbags and compare to our bytes."""
        rng = np.random.default_rng(1)
        n = 7
        pts = np.zeros(n, CP_ROS1)
        pts["offset_time"] = np.arange(n) * 4167
        pts["x"] = rng.normal(size=n)
        pts["y"] = rng.normal(size=n)
        pts["z"] = rng.normal(size=n)
        pts["reflectivity"] = np.arange(n) * 3
        pts["tag"] = 0x10
        pts["line"] = np.arange(n) % 6
        ours = self.custom(1_700_000_000_123_456_789, 1_700_000_000_123_456_789, pts, "livox_frame", 5)
        for ros1, ts in ((True, self.ts1), (False, self.ts2)):
            P = ts.types[LIVOX_PT]
            M = ts.types[LIVOX_MSG]
            msg = M(header=_header(ts, ros1, 1_700_000_000_123_456_789, "livox_frame", 5),
                    timebase=1_700_000_000_123_456_789, point_num=n, lidar_id=0,
                    rsvd=np.zeros(3, np.uint8),
                    points=[P(offset_time=int(p["offset_time"]), x=float(p["x"]), y=float(p["y"]),
                              z=float(p["z"]), reflectivity=int(p["reflectivity"]), tag=int(p["tag"]),
                              line=int(p["line"])) for p in pts])
            ref = bytes(ts.serialize_ros1(msg, LIVOX_MSG) if ros1 else ts.serialize_cdr(msg, LIVOX_MSG))
            mine = ours["ros1" if ros1 else "cdr"]
            if ref != mine:
                raise AssertionError(f"CustomMsg {'ROS1' if ros1 else 'CDR'} serialisation mismatch")
        return True


class BagSet:
    """Writes the same message stream into several containers.

    formats: subset of {'ros1', 'ros2', 'mcap', 'db3', 'ros1mcap'}
      ros1     -> <name>.bag              (rosbags, ROS 1 v2.0; chunks per `ros1_compression`)
      ros2     -> <name>_ros2/            (rosbags, rosbag2 v9, MCAP storage)
      mcap     -> <name>.mcap             (rosbags MCAP storage, zstd chunks; moved out of its dir)
      db3      -> <name>_ros2_sqlite3/    (rosbags, rosbag2 v9, sqlite3 storage)
      ros1mcap -> <name>_ros1.mcap        (python `mcap` writer, ROS 1 encoding, zstd chunks)
    """

    def __init__(self, outdir: Path, name: str, formats, ser: Serializer, topics,
                 ros1_compression="none", ros2_compress=False, head_formats=(), head_until_ns=None):
        self.head_formats = set(head_formats)
        self.head_until_ns = head_until_ns
        self.head_counts = {t: 0 for t in topics}
        self.outdir = Path(outdir)
        self.name = name
        self.formats = list(formats)
        self.ser = ser
        self.w = {}
        self.conn = {}
        self.counts = {t: 0 for t in topics}
        self.ros1mcap = None
        self._tmp_mcap = None
        for f in self.formats:
            if f == "ros1":
                p = self.outdir / f"{name}.bag"
                p.unlink(missing_ok=True)
                w = Writer1(p)
                if ros1_compression != "none":
                    w.set_compression(getattr(Writer1.CompressionFormat, ros1_compression.upper()))
                w.open()
                self.w[f] = w
                self.conn[f] = {t: w.add_connection(t, ty, typestore=ser.ts1) for t, ty in topics.items()}
            elif f in ("ros2", "mcap", "db3"):
                if f == "ros2":
                    p = self.outdir / f"{name}_ros2"
                elif f == "db3":
                    p = self.outdir / f"{name}_ros2_sqlite3"
                else:
                    p = self.outdir / f".{name}_bare_tmp"
                    self._tmp_mcap = p
                if p.exists():
                    shutil.rmtree(p)
                w = Writer2(p, version=9,
                            storage_plugin=StoragePlugin.SQLITE3 if f == "db3" else StoragePlugin.MCAP)
                if f == "mcap" or (f == "ros2" and ros2_compress):
                    w.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
                w.open()
                self.w[f] = w
                self.conn[f] = {t: w.add_connection(t, ty, typestore=ser.ts2) for t, ty in topics.items()}
            elif f == "ros1mcap":
                from mcap.writer import CompressionType, Writer as McapWriter

                p = self.outdir / f"{name}_ros1.mcap"
                self._r1m_file = open(p, "wb")
                w = McapWriter(self._r1m_file, compression=CompressionType.ZSTD)
                w.start(profile="ros1", library="mmsim")
                self.w[f] = w
                self.conn[f] = {}
                for t, ty in topics.items():
                    msgdef, md5 = ser.ts1.generate_msgdef(ty)
                    sid = w.register_schema(name=ty.replace("/msg/", "/"), encoding="ros1msg",
                                            data=msgdef.encode())
                    cid = w.register_channel(topic=t, message_encoding="ros1", schema_id=sid,
                                             metadata={"md5sum": md5})
                    self.conn[f][t] = cid
                self._r1m_seq = 0
            else:
                raise ValueError(f"unknown format {f}")

    def write(self, topic, log_ns, payload, publish_ns=None):
        self.counts[topic] += 1
        in_head = self.head_until_ns is None or log_ns < self.head_until_ns
        if in_head:
            self.head_counts[topic] += 1
        for f in self.formats:
            if f in self.head_formats and not in_head:
                continue
            c = self.conn[f][topic]
            if f == "ros1":
                self.w[f].write(c, log_ns, payload["ros1"])
            elif f == "ros1mcap":
                self.w[f].add_message(channel_id=c, log_time=log_ns, data=payload["ros1"],
                                      publish_time=publish_ns if publish_ns is not None else log_ns,
                                      sequence=self.counts[topic] - 1)
            else:
                self.w[f].write(c, log_ns, payload["cdr"])

    def close(self):
        for f, w in self.w.items():
            if f == "ros1mcap":
                w.finish()
                self._r1m_file.close()
            else:
                w.close()
        if self._tmp_mcap is not None:
            src = self._tmp_mcap / f"{self._tmp_mcap.name}.mcap"
            dst = self.outdir / f"{self.name}.mcap"
            dst.unlink(missing_ok=True)
            shutil.move(str(src), str(dst))
            shutil.rmtree(self._tmp_mcap)
