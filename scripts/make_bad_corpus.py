#!/usr/bin/env python3
"""Write the bad-input corpus testdata/bad/ (< 3 MB): every file is broken in one documented way,
and tests/bad_corpus.rs and cli/tests/bad_corpus_cli.rs replay each one (the Rust tests list what
each file must produce; a file without an entry there fails the test).

The first six files (corrupt/absurd chunks, wrong compression, broken payloads) are written by
scripts/gen_fixtures.py's write_bad(); this script calls it and then adds:
  truncations at record boundaries and inside records (MCAP, ROS 1, ROS 2 MCAP folder, sqlite3),
  flipped bytes, absurd lengths, wrong message types on the rig's topics, empty topics, a bag
  without IMU; inputs are the committed fixtures (testdata/fixtures) and the tiny example
  recording (testdata/tiny).
Run: .venv/bin/python scripts/make_bad_corpus.py   (needs rosbags==0.11.9, numpy, mcap)
"""
import io
import shutil
import struct
import sys
from pathlib import Path

from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer as McapWriter

sys.path.insert(0, str(Path(__file__).resolve().parent))
import gen_fixtures as gf  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
TD = ROOT / "testdata"
BAD = TD / "bad"
FIX = TD / "fixtures"


def mcap_records(buf):
    """(offset, opcode, length) of every top-level MCAP record, header to footer."""
    out, pos = [], 8
    while pos + 9 <= len(buf):
        op, ln = buf[pos], int.from_bytes(buf[pos + 1:pos + 9], "little")
        out.append((pos, op, ln))
        if op == 0x02:
            break
        pos += 9 + ln
    return out


def ros1_records(buf):
    """(offset, op, header_len, data_len) of every top-level ROS 1 record after the magic."""
    out, pos = [], 13
    while pos + 4 <= len(buf):
        hlen = int.from_bytes(buf[pos:pos + 4], "little")
        h = buf[pos + 4:pos + 4 + hlen]
        dlen = int.from_bytes(buf[pos + 4 + hlen:pos + 8 + hlen], "little")
        op, p = None, 0
        while p + 4 <= len(h):
            n = int.from_bytes(h[p:p + 4], "little")
            f = h[p + 4:p + 4 + n]
            if f.startswith(b"op="):
                op = f[3]
            p += 4 + n
        out.append((pos, op, hlen, dlen))
        pos += 8 + hlen + dlen
    return out


def messages(path):
    """(topic, schema name, schema encoding, message encoding, log_time, data) in log-time order."""
    with open(path, "rb") as fh:
        return [(c.topic, s.name, s.encoding, c.message_encoding, m.log_time, m.data)
                for s, c, m in make_reader(fh).iter_messages(log_time_order=True)]


def write_mcap(path, msgs, topics=None, compression=CompressionType.ZSTD):
    """MCAP of msgs; `topics` (topic -> (type, encoding)) registers channels even without messages."""
    with open(path, "wb") as fh:
        w = McapWriter(fh, compression=compression)
        w.start(profile="ros1", library="mmslam-bad-corpus")
        ids = {}

        def channel(topic, ty, enc):
            if topic not in ids:
                sid = w.register_schema(name=ty, encoding="ros1msg", data=b"")
                ids[topic] = w.register_channel(topic=topic, message_encoding=enc, schema_id=sid)
            return ids[topic]

        for topic, (ty, enc) in (topics or {}).items():
            channel(topic, ty, enc)
        for topic, ty, _, enc, t, data in msgs:
            w.add_message(channel(topic, ty, enc), log_time=t, data=data, publish_time=t)
        w.finish()


def flip(buf, start, n, mask=0xA5):
    b = bytearray(buf)
    for i in range(start, min(start + n, len(b))):
        b[i] ^= mask
    return bytes(b)


def main():
    ros1, ros2 = gf.stores()
    # Draw the fixture data first, as gen_fixtures.main() does, so that write_bad() sees the
    # same random state and rewrites the original six files byte for byte.
    gf.schedule(gf.make_clouds(), gf.make_livox(), gf.make_imu())
    gf.write_bad(ros1, ros2)  # rmtree + the original six files

    # --- MCAP (ROS 1 payloads, zstd chunks) ---
    mc = (FIX / "ros1_zstd.mcap").read_bytes()
    recs = mcap_records(mc)
    chunks = [r for r in recs if r[1] == 0x06]
    second = chunks[1]
    (BAD / "mcap_cut_in_magic.mcap").write_bytes(mc[:5])
    (BAD / "mcap_cut_at_record_boundary.mcap").write_bytes(mc[:second[0] + 9 + second[2]])
    (BAD / "mcap_cut_inside_chunk.mcap").write_bytes(mc[:second[0] + 9 + second[2] // 2])
    data_end = next(r for r in recs if r[1] == 0x0F)
    (BAD / "mcap_cut_in_summary.mcap").write_bytes(mc[:data_end[0] + 9 + data_end[2] + 40])
    # Flipped bytes inside the records of an uncompressed chunk: payloads and record framing.
    plain = messages(FIX / "ros1_zstd.mcap")
    buf = io.BytesIO()
    with buf:
        w = McapWriter(buf, compression=CompressionType.NONE)
        w.start(profile="ros1", library="mmslam-bad-corpus")
        ids = {}
        for topic, ty, _, enc, t, data in plain[:40]:
            if topic not in ids:
                sid = w.register_schema(name=ty, encoding="ros1msg", data=b"")
                ids[topic] = w.register_channel(topic=topic, message_encoding=enc, schema_id=sid)
            w.add_message(ids[topic], log_time=t, data=data, publish_time=t)
        w.finish()
        pm = buf.getvalue()
    pr = mcap_records(pm)
    ch = next(r for r in pr if r[1] == 0x06)
    (BAD / "mcap_flipped_bytes.mcap").write_bytes(flip(pm, ch[0] + 9 + ch[2] // 3, 64))
    # A channel record whose topic string claims 2^31 - 1 bytes.
    chan = next(r for r in pr if r[1] == 0x04)
    b = bytearray(pm)
    b[chan[0] + 9 + 4:chan[0] + 9 + 8] = (0x7FFFFFFF).to_bytes(4, "little")
    (BAD / "absurd_string_length.mcap").write_bytes(bytes(b))

    # --- ROS 1 bag (uncompressed chunks) ---
    rb = (FIX / "ros1_none.bag").read_bytes()
    rr = ros1_records(rb)
    rchunks = [r for r in rr if r[1] == 0x05]
    c2 = rchunks[1]
    c2_end = c2[0] + 8 + c2[2] + c2[3]
    (BAD / "ros1_cut_at_record_boundary.bag").write_bytes(rb[:c2_end])
    (BAD / "ros1_cut_inside_chunk.bag").write_bytes(rb[:c2[0] + 8 + c2[2] + c2[3] // 2])
    index_pos = next(r for r in rr if r[1] == 0x07)[0]
    (BAD / "ros1_cut_in_index.bag").write_bytes(rb[:index_pos + 30])
    # Bytes inside the first chunk overwritten (they land in the message definition text of the
    # connection record the chunk repeats; the messages themselves are intact).
    c1 = rchunks[0]
    (BAD / "ros1_flipped_bytes.bag").write_bytes(flip(rb, c1[0] + 8 + c1[2] + 200, 48))
    # The first chunk's header length field claims 0xFFFFFFF0 bytes.
    b = bytearray(rb)
    b[c1[0]:c1[0] + 4] = (0xFFFFFFF0).to_bytes(4, "little")
    (BAD / "ros1_absurd_header_length.bag").write_bytes(bytes(b))
    # Bag header without index (interrupted recording).
    b = bytearray(rb)
    at = b.index(b"index_pos=") + len(b"index_pos=")
    b[at:at + 8] = bytes(8)
    (BAD / "ros1_no_index.bag").write_bytes(bytes(b))

    # --- ROS 2: MCAP storage folder cut inside a chunk; sqlite3 cut and flipped ---
    d = BAD / "ros2_mcap_truncated"
    d.mkdir()
    shutil.copy(FIX / "ros2_mcap/metadata.yaml", d / "metadata.yaml")
    r2 = (FIX / "ros2_mcap/ros2_mcap.mcap").read_bytes()
    c = [r for r in mcap_records(r2) if r[1] == 0x06][-1]
    (d / "ros2_mcap.mcap").write_bytes(r2[:c[0] + 9 + c[2] // 2])
    db = (FIX / "ros2_sqlite/ros2_sqlite.db3").read_bytes()
    page = int.from_bytes(db[16:18], "big") or 65536
    (BAD / "sqlite_cut_at_page_boundary.db3").write_bytes(db[:page * 3])
    (BAD / "sqlite_cut_inside_page.db3").write_bytes(db[:page * 5 + page // 2])
    (BAD / "sqlite_flipped_bytes.db3").write_bytes(flip(db, page + 8, 64))
    (BAD / "sqlite_empty_file.db3").write_bytes(b"SQLite format 3\x00")

    # --- Tiny recording: wrong types, empty topics, no IMU (ROS 1 MCAP, zstd) ---
    tiny = messages(TD / "tiny/tiny_ros1.mcap")
    head = [m for m in tiny if m[4] < tiny[0][4] + 150_000_000]
    imu = [m for m in head if m[0] == "/livox/imu"]
    cloud = next(m for m in head if m[0] == "/velodyne_points")
    # An Imu on the rig's LiDAR topic: the declared type is Imu.
    swapped = [m for m in head if m[0] != "/velodyne_points"]
    swapped += [("/velodyne_points",) + m[1:] for m in imu[:5]]
    write_mcap(BAD / "imu_type_on_lidar_topic.mcap", sorted(swapped, key=lambda m: m[4]))
    # Type says PointCloud2, payloads are Imu messages (a lying writer).
    lying = [m for m in head if m[0] != "/velodyne_points"]
    lying += [("/velodyne_points", cloud[1], cloud[2], cloud[3], m[4], m[5]) for m in imu[:5]]
    write_mcap(BAD / "imu_payload_on_lidar_topic.mcap", sorted(lying, key=lambda m: m[4]))
    # Every rig topic present but without messages.
    topics = {m[0]: (m[1], m[3]) for m in tiny}
    write_mcap(BAD / "empty_topics.mcap", [], topics)
    # No IMU at all.
    write_mcap(BAD / "no_imu.mcap", [m for m in head if m[0] != "/livox/imu"])

    # Inputs the fuzzers found (fuzz/regressions), kept as they were found, prefixed fuzz_.
    for f in sorted((ROOT / "fuzz" / "regressions").glob("*")):
        shutil.copy(f, BAD / f"fuzz_{f.name}")

    total = sum(p.stat().st_size for p in BAD.rglob("*") if p.is_file())
    print(f"wrote {BAD}: {sum(1 for p in BAD.rglob('*') if p.is_file())} files, {total} bytes")


if __name__ == "__main__":
    main()
