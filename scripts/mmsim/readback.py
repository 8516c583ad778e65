"""Reading the simulator's output back (for tests, plots and baselines).

Containers are opened with `rosbags` (AnyReader for ROS 1 bags and ROS 2 bag
directories, the rosbag2 MCAP reader for bare .mcap files).  Message bytes are
decoded either with rosbags (exact, slow for 24 000-point CustomMsgs) or with
the small numpy decoders below (fast); the tests check that both agree.
"""

from __future__ import annotations

import math
import struct
import tomllib
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from .rosio import CP_CDR, CP_ROS1, LIVOX_MSG, LIVOX_PT, CUSTOM_MSG, CUSTOM_POINT_MSG


def open_reader(path):
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    path = Path(path)
    ts = get_typestore(Stores.ROS2_HUMBLE if path.is_dir() or path.suffix == ".mcap" else Stores.ROS1_NOETIC)
    add = {}
    add.update(get_types_from_msg(CUSTOM_POINT_MSG, LIVOX_PT))
    add.update(get_types_from_msg(CUSTOM_MSG, LIVOX_MSG))
    ts.register(add)
    return AnyReader([path], default_typestore=ts)


def iter_raw(path, topics=None):
    """Yields (topic, msgtype, log_ns, rawbytes, is_ros1) in log-time order."""
    path = Path(path)
    with open_reader(path) as reader:
        conns = [c for c in reader.connections if topics is None or c.topic in topics]
        is_ros1 = path.suffix == ".bag"
        for c, ts, raw in reader.messages(connections=conns):
            yield c.topic, c.msgtype, ts, bytes(raw), is_ros1


def _u32(b, o):
    return struct.unpack_from("<I", b, o)[0]


def parse_header(b, ros1):
    if ros1:
        seq, sec, nsec, ln = struct.unpack_from("<IIII", b, 0)
        fid = b[16:16 + ln].decode()
        return dict(seq=seq, stamp_ns=sec * 1_000_000_000 + nsec, frame_id=fid), 16 + ln
    sec, nsec, ln = struct.unpack_from("<iII", b, 4)
    fid = b[16:16 + ln - 1].decode()
    return dict(stamp_ns=sec * 1_000_000_000 + nsec, frame_id=fid), 16 + ln


def decode_pointcloud2(b, ros1):
    h, o = parse_header(b, ros1)
    base = 0 if ros1 else 4

    def al(o, n):
        return o if ros1 else base + ((o - base + n - 1) // n) * n

    o = al(o, 4)
    height, width, nf = struct.unpack_from("<III", b, o)
    o += 12
    fields = []
    for _ in range(nf):
        o = al(o, 4)
        ln = _u32(b, o)
        o += 4
        name = b[o:o + ln].decode().rstrip("\x00")
        o += ln
        o = al(o, 4)
        off = _u32(b, o)
        dt = b[o + 4]
        o += 5
        o = al(o, 4)
        cnt = _u32(b, o)
        o += 4
        fields.append((name, off, dt, cnt))
    big = b[o]
    o += 1
    o = al(o, 4)
    point_step, row_step = struct.unpack_from("<II", b, o)
    o += 8
    o = al(o, 4)
    ln = _u32(b, o)
    o += 4
    data = b[o:o + ln]
    dense = b[o + ln]
    np_t = {1: "i1", 2: "u1", 3: "<i2", 4: "<u2", 5: "<i4", 6: "<u4", 7: "<f4", 8: "<f8"}
    dtype = np.dtype({"names": [f[0] for f in fields], "formats": [np_t[f[2]] for f in fields],
                      "offsets": [f[1] for f in fields], "itemsize": point_step})
    arr = np.frombuffer(data, dtype, count=height * width)
    return dict(header=h, height=height, width=width, fields=fields, is_bigendian=bool(big),
                point_step=point_step, row_step=row_step, is_dense=bool(dense), points=arr)


def decode_custom(b, ros1):
    h, o = parse_header(b, ros1)
    if ros1:
        timebase, n, lid = struct.unpack_from("<QIB", b, o)
        o += 13 + 3
        cnt = _u32(b, o)
        o += 4
        pts = np.frombuffer(b, CP_ROS1, count=cnt, offset=o)
    else:
        base = 4
        o = base + ((o - base + 7) // 8) * 8
        timebase, n, lid = struct.unpack_from("<QIB", b, o)
        o += 16
        cnt = _u32(b, o)
        o += 4
        buf = b[o:] + b"\x00"  # restore the missing final padding byte
        pts = np.frombuffer(buf, CP_CDR, count=cnt)
    return dict(header=h, timebase=timebase, point_num=n, lidar_id=lid, points=pts)


def decode_imu(b, ros1):
    h, o = parse_header(b, ros1)
    if not ros1:
        o = 4 + ((o - 4 + 7) // 8) * 8
    v = struct.unpack_from("<4d9d3d9d3d9d", b, o)
    return dict(header=h, orientation=v[0:4], orientation_covariance=v[4:13], angular_velocity=v[13:16],
                angular_velocity_covariance=v[16:25], linear_acceleration=v[25:28],
                linear_acceleration_covariance=v[28:37])


# ------------------------------------------------------------------ ground truth helpers
def load_tum(path):
    rows = []
    for line in Path(path).read_text().splitlines():
        if not line or line.startswith("#"):
            continue
        s, *rest = line.split()
        sec, frac = s.split(".")
        rows.append((int(sec) * 1_000_000_000 + int(frac.ljust(9, "0")[:9]), *map(float, rest)))
    a = np.array([r[1:] for r in rows])
    t_ns = np.array([r[0] for r in rows], np.int64)
    return t_ns, a[:, :3], a[:, 3:7]


class GtInterp:
    def __init__(self, tum_path):
        self.t_ns, self.p, self.q = load_tum(tum_path)
        self.t0 = int(self.t_ns[0])
        self.ts = (self.t_ns - self.t0) * 1e-9
        self.slerp = Slerp(self.ts, Rotation.from_quat(self.q))

    def pose(self, t_ns):
        """t_ns: int64 absolute ns in the IMU clock -> R (N,3,3), p (N,3)."""
        t = (np.asarray(t_ns, np.int64) - self.t0) * 1e-9
        t = np.clip(t, self.ts[0], self.ts[-1])
        p = np.stack([np.interp(t, self.ts, self.p[:, k]) for k in range(3)], 1)
        return self.slerp(t).as_matrix(), p


def load_rig(path):
    with open(path, "rb") as f:
        rig = tomllib.load(f)
    out = {}
    for name, s in rig["sensors"].items():
        bfs = s["body_from_sensor"]
        out[name] = dict(topic=s["topic"], kind=s["kind"], time_offset_s=s["time_offset_s"],
                         R=Rotation.from_quat(bfs["rotation_xyzw"]).as_matrix(),
                         t=np.array(bfs["translation"], float), raw=s)
    return out


def velodyne_world_points(pc, rig_v, gt, use_point_time=True, R_err=None):
    """Velodyne cloud -> world points using per-point times, extrinsic and clock offset."""
    pts = pc["points"]
    stamp_ns = pc["header"]["stamp_ns"]
    off_ns = int(round(rig_v["time_offset_s"] * 1e9))
    dt = pts["time"].astype(np.float64) if use_point_time else np.zeros(len(pts))
    t_ns = stamp_ns + off_ns + np.round(dt * 1e9).astype(np.int64)
    R_wb, p_wb = gt.pose(t_ns)
    R = rig_v["R"] if R_err is None else rig_v["R"] @ R_err
    xyz = np.stack([pts["x"], pts["y"], pts["z"]], 1).astype(np.float64)
    pb = xyz @ R.T + rig_v["t"]
    return np.einsum("nij,nj->ni", R_wb, pb) + p_wb


def livox_world_points(cm, rig_l, gt, use_point_time=True, R_err=None):
    pts = cm["points"]
    valid = (pts["x"] != 0) | (pts["y"] != 0) | (pts["z"] != 0)
    pts = pts[valid]
    off_ns = int(round(rig_l["time_offset_s"] * 1e9))
    ot = pts["offset_time"].astype(np.int64)
    t_ns = cm["timebase"] + off_ns + (ot if use_point_time else np.zeros_like(ot))
    R_wb, p_wb = gt.pose(t_ns)
    R = rig_l["R"] if R_err is None else rig_l["R"] @ R_err
    xyz = np.stack([pts["x"], pts["y"], pts["z"]], 1).astype(np.float64)
    pb = xyz @ R.T + rig_l["t"]
    return np.einsum("nij,nj->ni", R_wb, pb) + p_wb


def near_objects(scene, pts, inflate=0.06):
    """True for points within `inflate` of any non-wall primitive (boxes and cylinders)."""
    near = np.zeros(len(pts), bool)
    walls = set(scene.walls)
    for k in range(scene.n_prims):
        if k in walls:
            continue
        c = scene.a_center[k]
        h = scene.a_half[k] + inflate
        if scene.a_kind[k] == 0:
            q = (pts - c) @ scene.a_rot[k]
            near |= (np.abs(q[:, 0]) < h[0]) & (np.abs(q[:, 1]) < h[1]) & (np.abs(q[:, 2]) < h[2])
        else:
            d = np.hypot(pts[:, 0] - c[0], pts[:, 1] - c[1])
            near |= (d < scene.a_rad[k] + inflate) & (np.abs(pts[:, 2] - c[2]) < h[2])
    return near


def wall_residuals(scene, pts, gate=0.25, min_face_area=1.0, margin=0.15):
    """Signed point-to-plane residuals of world points to the large faces of the
    scene's wall boxes.  A point is assigned to the nearest face plane among the
    faces whose rectangle (shrunk by `margin` at the edges) contains its
    projection, if that distance is below `gate`.  Returns residuals (M,)."""
    pts = pts[~near_objects(scene, pts)]
    res_best = np.full(len(pts), np.inf)
    for k in scene.walls:
        c = scene.a_center[k]
        R = scene.a_rot[k]
        h = scene.a_half[k]
        q = (pts - c) @ R  # local coords
        for ax in range(3):
            o1, o2 = [a for a in range(3) if a != ax]
            if 4 * h[o1] * h[o2] < min_face_area:
                continue
            inside = (np.abs(q[:, o1]) < h[o1] - margin) & (np.abs(q[:, o2]) < h[o2] - margin)
            for sgn in (1.0, -1.0):
                r = sgn * q[:, ax] - h[ax]
                better = inside & (np.abs(r) < np.abs(res_best))
                res_best[better] = r[better]
    ok = np.abs(res_best) < gate
    return res_best[ok]
