//! Decode throughput per container: open + read + decode every PointCloud2 of a synthetic
//! VLP-16-like bag (100 clouds x 28 800 points, XYZIRT, point_step 22), in MB/s of message
//! payload and points/s. Also the bare PointCloud2 / CustomMsg decoders on one message.
//! Run: `cargo bench --bench decode` (numbers in docs/benchmarks.md, "Decode throughput").
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests may unwrap

use divan::Bencher;
use divan::counter::{BytesCount, ItemsCount};
use mmslam::bag;
use mmslam::calib::SensorId;
use mmslam::decode::{self, Encoding};
use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

const CLOUDS: usize = 100;
const POINTS: usize = 28_800;

fn main() {
    eprintln!("params: clouds={CLOUDS} points_per_cloud={POINTS} layout=XYZIRT point_step=22");
    divan::main();
}

/// Little serializer for both flavours (CDR aligns relative to the byte after the header).
struct Ser {
    buf: Vec<u8>,
    cdr: bool,
}

impl Ser {
    fn new(cdr: bool) -> Self {
        let buf = if cdr { vec![0, 1, 0, 0] } else { Vec::new() };
        Ser { buf, cdr }
    }
    fn align(&mut self, n: usize) {
        while self.cdr && !(self.buf.len() - 4).is_multiple_of(n) {
            self.buf.push(0);
        }
    }
    fn u8(&mut self, v: u8) {
        self.buf.push(v);
    }
    fn u32(&mut self, v: u32) {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }
    fn u64(&mut self, v: u64) {
        self.align(8);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }
    fn f32(&mut self, v: f32) {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }
    fn string(&mut self, s: &str) {
        let nul = usize::from(self.cdr);
        self.u32((s.len() + nul) as u32);
        self.buf.extend_from_slice(s.as_bytes());
        if self.cdr {
            self.buf.push(0);
        }
    }
    fn header(&mut self, ns: u64) {
        if !self.cdr {
            self.u32(0);
        }
        self.u32((ns / 1_000_000_000) as u32);
        self.u32((ns % 1_000_000_000) as u32);
        self.string("velodyne");
    }
}

fn cloud(cdr: bool, stamp: u64, k: usize) -> Vec<u8> {
    let mut s = Ser::new(cdr);
    s.header(stamp);
    s.u32(1);
    s.u32(POINTS as u32);
    let fields = [
        ("x", 0, 7),
        ("y", 4, 7),
        ("z", 8, 7),
        ("intensity", 12, 7),
        ("ring", 16, 4),
        ("time", 18, 7),
    ];
    s.u32(fields.len() as u32);
    for (n, off, dt) in fields {
        s.string(n);
        s.u32(off);
        s.u8(dt);
        s.u32(1);
    }
    s.u8(0);
    s.u32(22);
    s.u32(22 * POINTS as u32);
    s.u32(22 * POINTS as u32);
    for i in 0..POINTS {
        let a = (i + k) as f32 * 0.01;
        for v in [
            10.0 * a.cos(),
            10.0 * a.sin(),
            (i % 16) as f32 * 0.1 - 0.8,
            (i % 255) as f32,
        ] {
            s.buf.extend_from_slice(&v.to_le_bytes());
        }
        s.buf.extend_from_slice(&((i % 16) as u16).to_le_bytes());
        s.buf
            .extend_from_slice(&(-0.1 + i as f32 * 0.1 / POINTS as f32).to_le_bytes());
    }
    s.u8(1);
    s.buf
}

fn livox(cdr: bool, stamp: u64) -> Vec<u8> {
    let mut s = Ser::new(cdr);
    s.header(stamp);
    s.u64(stamp);
    s.u32(POINTS as u32);
    s.u8(0);
    for _ in 0..3 {
        s.u8(0);
    }
    s.u32(POINTS as u32);
    for i in 0..POINTS {
        s.u32(i as u32 * 3472);
        s.f32(i as f32 * 0.001);
        s.f32(1.0);
        s.f32(-0.5);
        s.u8(100);
        s.u8(0);
        s.u8((i % 6) as u8);
    }
    s.buf
}

fn stamp(k: usize) -> u64 {
    1_700_000_000_000_000_000 + k as u64 * 100_000_000
}

fn write_mcap(path: &Path, compression: Option<mcap::Compression>) {
    let f = std::io::BufWriter::new(std::fs::File::create(path).unwrap());
    let mut w = mcap::WriteOptions::new()
        .compression(compression)
        .profile("ros2")
        .library("mmslam-bench")
        .create(f)
        .unwrap();
    let sch = w
        .add_schema("sensor_msgs/msg/PointCloud2", "ros2msg", b"")
        .unwrap();
    let ch = w
        .add_channel(sch, "/velodyne_points", "cdr", &BTreeMap::new())
        .unwrap();
    for k in 0..CLOUDS {
        let h = mcap::records::MessageHeader {
            channel_id: ch,
            sequence: k as u32,
            log_time: stamp(k),
            publish_time: stamp(k),
        };
        w.write_to_known_channel(&h, &cloud(true, stamp(k), k))
            .unwrap();
    }
    w.finish().unwrap();
}

fn write_db3(dir: &Path) {
    let db = dir.join("bag.db3");
    let c = rusqlite::Connection::open(&db).unwrap();
    c.execute_batch("CREATE TABLE topics(id INTEGER PRIMARY KEY, name TEXT, type TEXT, serialization_format TEXT, offered_qos_profiles TEXT); CREATE TABLE messages(id INTEGER PRIMARY KEY, topic_id INTEGER, timestamp INTEGER, data BLOB); INSERT INTO topics VALUES(1, '/velodyne_points', 'sensor_msgs/msg/PointCloud2', 'cdr', '');").unwrap();
    for k in 0..CLOUDS {
        c.execute(
            "INSERT INTO messages(topic_id, timestamp, data) VALUES(1, ?1, ?2)",
            rusqlite::params![stamp(k) as i64, cloud(true, stamp(k), k)],
        )
        .unwrap();
    }
}

/// A ROS 1 bag record: header fields then data.
fn record(out: &mut Vec<u8>, fields: &[(&str, &[u8])], data: &[u8]) {
    let mut h = Vec::new();
    for (k, v) in fields {
        h.extend_from_slice(&((k.len() + 1 + v.len()) as u32).to_le_bytes());
        h.extend_from_slice(k.as_bytes());
        h.push(b'=');
        h.extend_from_slice(v);
    }
    out.extend_from_slice(&(h.len() as u32).to_le_bytes());
    out.extend_from_slice(&h);
    out.extend_from_slice(&(data.len() as u32).to_le_bytes());
    out.extend_from_slice(data);
}

fn ros_time(ns: u64) -> [u8; 8] {
    let mut t = [0u8; 8];
    t[..4].copy_from_slice(&((ns / 1_000_000_000) as u32).to_le_bytes());
    t[4..].copy_from_slice(&((ns % 1_000_000_000) as u32).to_le_bytes());
    t
}

/// Uncompressed ROS 1 bag, one chunk per 10 clouds.
fn write_ros1(path: &Path) {
    let conn_data = {
        let mut f = Vec::new();
        for (k, v) in [
            ("topic", "/velodyne_points"),
            ("type", "sensor_msgs/PointCloud2"),
            ("md5sum", "1158d486dd51d683ce2f1be655c3c181"),
            ("message_definition", "(omitted)"),
            ("callerid", "/bench"),
        ] {
            f.extend_from_slice(&((k.len() + 1 + v.len()) as u32).to_le_bytes());
            f.extend_from_slice(format!("{k}={v}").as_bytes());
        }
        f
    };
    let conn = |out: &mut Vec<u8>| {
        record(
            out,
            &[
                ("op", &[7]),
                ("conn", &0u32.to_le_bytes()),
                ("topic", b"/velodyne_points"),
            ],
            &conn_data,
        )
    };
    let mut body = Vec::new();
    let mut infos = Vec::new();
    for c in 0..CLOUDS / 10 {
        let mut chunk = Vec::new();
        conn(&mut chunk);
        let mut index = Vec::new();
        for k in c * 10..c * 10 + 10 {
            index.extend_from_slice(&ros_time(stamp(k)));
            index.extend_from_slice(&(chunk.len() as u32).to_le_bytes());
            record(
                &mut chunk,
                &[
                    ("op", &[2]),
                    ("conn", &0u32.to_le_bytes()),
                    ("time", &ros_time(stamp(k))),
                ],
                &cloud(false, stamp(k), k),
            );
        }
        infos.push((body.len(), stamp(c * 10), stamp(c * 10 + 9)));
        record(
            &mut body,
            &[
                ("op", &[5]),
                ("compression", b"none"),
                ("size", &(chunk.len() as u32).to_le_bytes()),
            ],
            &chunk,
        );
        record(
            &mut body,
            &[
                ("op", &[4]),
                ("ver", &1u32.to_le_bytes()),
                ("conn", &0u32.to_le_bytes()),
                ("count", &10u32.to_le_bytes()),
            ],
            &index,
        );
    }
    let magic = b"#ROSBAG V2.0\n";
    let header_len = 4096 + 8;
    let start = magic.len() + header_len;
    let index_pos = (start + body.len()) as u64;
    let mut out = magic.to_vec();
    let mut head = Vec::new();
    record(
        &mut head,
        &[
            ("op", &[3]),
            ("index_pos", &index_pos.to_le_bytes()),
            ("conn_count", &1u32.to_le_bytes()),
            ("chunk_count", &((CLOUDS / 10) as u32).to_le_bytes()),
        ],
        &[],
    );
    let pad = header_len - head.len();
    head.truncate(head.len() - 4);
    head.extend_from_slice(&((pad) as u32).to_le_bytes());
    head.extend(std::iter::repeat_n(b' ', pad));
    out.extend_from_slice(&head);
    out.extend_from_slice(&body);
    conn(&mut out);
    for (pos, a, b) in infos {
        let mut d = 0u32.to_le_bytes().to_vec();
        d.extend_from_slice(&10u32.to_le_bytes());
        let p = (start + pos) as u64;
        record(
            &mut out,
            &[
                ("op", &[6]),
                ("ver", &1u32.to_le_bytes()),
                ("chunk_pos", &p.to_le_bytes()),
                ("start_time", &ros_time(a)),
                ("end_time", &ros_time(b)),
                ("count", &1u32.to_le_bytes()),
            ],
            &d,
        );
    }
    std::fs::File::create(path)
        .unwrap()
        .write_all(&out)
        .unwrap();
}

fn data_dir() -> &'static PathBuf {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        // Generated once and kept (delete the folder after changing the generator).
        let d = std::env::temp_dir().join("mmslam-bench-decode-v1");
        if d.join("done").is_file() {
            return d;
        }
        std::fs::create_dir_all(&d).unwrap();
        write_mcap(&d.join("none.mcap"), None);
        write_mcap(&d.join("zstd.mcap"), Some(mcap::Compression::Zstd));
        write_mcap(&d.join("lz4.mcap"), Some(mcap::Compression::Lz4));
        std::fs::create_dir_all(d.join("db3")).unwrap();
        write_db3(&d.join("db3"));
        write_ros1(&d.join("plain.bag"));
        std::fs::write(d.join("done"), b"").unwrap();
        d
    })
}

const CONTAINERS: &[&str] = &[
    "none.mcap",
    "zstd.mcap",
    "lz4.mcap",
    "plain.bag",
    "db3/bag.db3",
];

#[divan::bench(args = CONTAINERS, sample_count = 10)]
fn container(b: Bencher, file: &str) {
    // MMSLAM_BENCH_ONLY=<file> skips the other containers, so `perf stat` can attribute CPU time
    // (useful on a shared machine where wall-clock samples include waiting for a core).
    let path = data_dir().join(file);
    if std::env::var("MMSLAM_BENCH_ONLY").is_ok_and(|only| only != file) {
        return b.bench(|| ());
    }
    let payload = (cloud(true, 0, 0).len() * CLOUDS) as u64;
    b.counter(BytesCount::new(payload))
        .counter(ItemsCount::new((POINTS * CLOUDS) as u64))
        .bench(|| {
            let src = bag::open(&path).unwrap();
            let t = &src.topics()[0];
            let mut n = 0;
            for m in src.messages(&[0]) {
                let m = m.unwrap();
                n += decode::decode_lidar(&m.data, &t.type_name, &t.encoding, SensorId(0))
                    .unwrap()
                    .scan
                    .points
                    .len();
            }
            assert_eq!(n, POINTS * CLOUDS);
        });
}

#[divan::bench(args = ["cdr", "ros1"])]
fn pointcloud2(b: Bencher, flavour: &str) {
    let (enc, msg) = if flavour == "cdr" {
        (Encoding::Cdr, cloud(true, stamp(0), 0))
    } else {
        (Encoding::Ros1, cloud(false, stamp(0), 0))
    };
    b.counter(BytesCount::new(msg.len() as u64))
        .counter(ItemsCount::new(POINTS as u64))
        .bench(|| {
            decode::decode_lidar(
                divan::black_box(&msg),
                "sensor_msgs/msg/PointCloud2",
                &enc,
                SensorId(0),
            )
            .unwrap()
        });
}

#[divan::bench(args = ["cdr", "ros1"])]
fn livox_custom(b: Bencher, flavour: &str) {
    let (enc, msg) = if flavour == "cdr" {
        (Encoding::Cdr, livox(true, stamp(0)))
    } else {
        (Encoding::Ros1, livox(false, stamp(0)))
    };
    b.counter(BytesCount::new(msg.len() as u64))
        .counter(ItemsCount::new(POINTS as u64))
        .bench(|| {
            decode::decode_lidar(
                divan::black_box(&msg),
                "livox_ros_driver2/msg/CustomMsg",
                &enc,
                SensorId(0),
            )
            .unwrap()
        });
}
