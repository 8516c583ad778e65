#!/usr/bin/env python3
"""Write the seed corpora of the fuzz targets into fuzz/corpus/<target>/ (kept small: < 2 MB).

Seeds are the committed fixtures and bad inputs, plus small *uncompressed* containers written
here (a fuzzer mutating a compressed chunk mostly breaks the compression, so uncompressed seeds
reach the record and payload parsers far more often) and single message payloads for the
decoder targets (first byte 0 = CDR, 1 = ROS 1, as the targets read it).
Run: .venv/bin/python scripts/make_fuzz_seeds.py   (needs mcap and rosbags, as gen_fixtures.py)
"""
import shutil
import tempfile
from pathlib import Path

from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer as McapWriter
from rosbags.rosbag1 import Writer as Ros1Writer
from rosbags.rosbag2 import StoragePlugin, Writer as Ros2Writer
from rosbags.typesys import Stores, get_typestore

ROOT = Path(__file__).resolve().parent.parent
TD = ROOT / "testdata"
OUT = ROOT / "fuzz" / "corpus"
T0 = 1_700_000_000_000_000_000


def first_messages(path, per_topic):
    """(topic, schema name, encoding, payload, log_time) of the first messages per topic."""
    out, seen = [], {}
    with open(path, "rb") as fh:
        for s, c, m in make_reader(fh).iter_messages():
            if seen.get(c.topic, 0) < per_topic:
                seen[c.topic] = seen.get(c.topic, 0) + 1
                out.append((c.topic, s.name, c.message_encoding, m.data, m.log_time))
    return out


def write_plain_mcap(path, msgs, profile, chunked):
    with open(path, "wb") as fh:
        w = McapWriter(fh, compression=CompressionType.NONE, use_chunking=chunked)
        w.start(profile=profile, library="mmslam-fuzz-seeds")
        ids = {}
        for topic, ty, enc, data, t in msgs:
            if topic not in ids:
                sid = w.register_schema(name=ty, encoding="ros2msg" if enc == "cdr" else "ros1msg", data=b"")
                ids[topic] = w.register_channel(topic=topic, message_encoding=enc, schema_id=sid)
            w.add_message(ids[topic], log_time=t, data=data, publish_time=t)
        w.finish()


def copy(target, *rels):
    d = OUT / target
    for rel in rels:
        src = TD / rel
        shutil.copy(src, d / src.name)


def main():
    shutil.rmtree(OUT, ignore_errors=True)
    for t in ["mcap", "ros1", "ros2_sqlite", "pointcloud2", "livox", "imu", "rig", "config",
              "trajectory", "pointfile"]:
        (OUT / t).mkdir(parents=True)
    cdr = first_messages(TD / "fixtures/ros2_mcap/ros2_mcap.mcap", 2)
    ros1 = first_messages(TD / "fixtures/ros1_lz4.mcap", 2)

    # Containers.
    copy("mcap", "fixtures/ros1_zstd.mcap", "bad/bad_messages.mcap", "bad/corrupt_chunk.mcap")
    write_plain_mcap(OUT / "mcap/plain_cdr_chunked.mcap", cdr, "ros2", True)
    write_plain_mcap(OUT / "mcap/plain_ros1_unchunked.mcap", ros1, "ros1", False)
    copy("ros1", "fixtures/ros1_none.bag", "fixtures/ros1_lz4.bag", "bad/absurd_chunk_size.bag")
    store = get_typestore(Stores.ROS1_NOETIC)
    pose = store.types["geometry_msgs/msg/PoseStamped"]
    hdr = store.types["std_msgs/msg/Header"]
    tm = store.types["builtin_interfaces/msg/Time"]
    geo = store.types
    with Ros1Writer(OUT / "ros1/pose.bag") as w:
        c = w.add_connection("/pose", "geometry_msgs/msg/PoseStamped", typestore=store)
        for i in range(3):
            msg = pose(header=hdr(seq=i, stamp=tm(sec=1700000000 + i, nanosec=0), frame_id="map"),
                       pose=geo["geometry_msgs/msg/Pose"](
                           position=geo["geometry_msgs/msg/Point"](x=float(i), y=0.0, z=0.0),
                           orientation=geo["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0)))
            w.write(c, T0 + i * 10**8, store.serialize_ros1(msg, "geometry_msgs/msg/PoseStamped"))
    # A small sqlite3 bag: two messages per topic, no compression.
    s2 = get_typestore(Stores.ROS2_HUMBLE)
    with tempfile.TemporaryDirectory() as tmp:
        bag = Path(tmp) / "b"
        with Ros2Writer(bag, version=8, storage_plugin=StoragePlugin.SQLITE3) as w:
            conns = {}
            for topic, ty, enc, data, t in cdr[:6]:
                if topic not in conns:
                    conns[topic] = w.add_connection(topic, ty, typestore=s2) if ty in s2.types else None
                if conns[topic] is not None:
                    w.write(conns[topic], t, data)
        db = next(bag.glob("*.db3"))
        shutil.copy(db, OUT / "ros2_sqlite/small.db3")

    # Payloads.
    kinds = {"sensor_msgs/msg/PointCloud2": "pointcloud2", "sensor_msgs/PointCloud2": "pointcloud2",
             "livox_ros_driver2/msg/CustomMsg": "livox", "livox_ros_driver/CustomMsg": "livox",
             "sensor_msgs/msg/Imu": "imu", "sensor_msgs/Imu": "imu"}
    done = set()
    for prefix, msgs in ((b"\x00", cdr), (b"\x01", ros1)):
        for topic, ty, enc, data, t in msgs:
            key = (prefix, topic)
            if key in done:
                continue
            done.add(key)
            name = topic.strip("/").replace("/", "_") + ("_cdr" if prefix == b"\x00" else "_ros1")
            (OUT / kinds[ty] / name).write_bytes(prefix + data)

    # Text files.
    shutil.copy(TD / "tiny/rig.toml", OUT / "rig/tiny_rig.toml")
    shutil.copy(TD / "tiny/mmslam.toml", OUT / "config/tiny_mmslam.toml")
    lines = (TD / "tiny/gt.tum").read_text().splitlines()
    (OUT / "trajectory/gt_head.tum").write_text("\n".join(lines[:12]) + "\n")
    kitti = "1 0 0 0.5 0 1 0 0 0 0 1 0\n1 0 0 1.0 0 1 0 0.1 0 0 1 0\n"
    (OUT / "trajectory/poses.kitti").write_text(kitti)
    (OUT / "trajectory/gt.csv").write_text(
        "#timestamp,p_x,p_y,p_z,q_w,q_x,q_y,q_z\n1403715273262142976,0.1,0.2,0.3,1,0,0,0\n")
    ply = (b"ply\nformat binary_little_endian 1.0\nelement vertex 2\nproperty float x\n"
           b"property float y\nproperty float z\nend_header\n" + bytes(24))
    (OUT / "pointfile/points.ply").write_bytes(b"\x00" + ply)
    pcd = (b"VERSION .7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 2\nHEIGHT 1\n"
           b"POINTS 2\nDATA binary\n" + bytes(24))
    (OUT / "pointfile/points.pcd").write_bytes(b"\x01" + pcd)
    (OUT / "pointfile/points.xyz").write_bytes(b"\x02x y z\n1 2 3\n4,5,6\n")
    total = sum(p.stat().st_size for p in OUT.rglob("*") if p.is_file())
    print(f"wrote {OUT} ({total} bytes)")


if __name__ == "__main__":
    main()
