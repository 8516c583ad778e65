//! Shared drivers for the fuzz targets: each one runs an input through a public mmslam entry
//! point as far as the input lets it get (open, list topics, read every message, decode it as
//! its topic's type, detect roles, iterate the decoded sensor stream). Errors are the expected
//! outcome for most inputs; a panic, an overflow (debug assertions), a timeout or an allocation
//! past `-rss_limit_mb` is a finding.

use mmslam::bag::{self, RoleOverrides, SensorStream};
use mmslam::calib::SensorId;
use mmslam::decode::{self, Encoding};
use mmslam::report::Reporter;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// One temporary folder per fuzzing process (libFuzzer runs inputs one after the other).
fn scratch() -> &'static Path {
    static DIR: OnceLock<tempfile::TempDir> = OnceLock::new();
    DIR.get_or_init(|| match tempfile::tempdir() {
        Ok(d) => d,
        Err(e) => panic!("fuzz harness: cannot create a temp dir: {e}"),
    })
    .path()
}

/// Write `data` to `<scratch>/<name>` and return the path.
pub fn temp_file(name: &str, data: &[u8]) -> PathBuf {
    let path = scratch().join(name);
    if let Err(e) = std::fs::write(&path, data) {
        panic!("fuzz harness: cannot write {}: {e}", path.display());
    }
    path
}

/// Decode one payload as `type_name` (both LiDAR and IMU decoders are tried for their types).
pub fn decode_payload(data: &[u8], type_name: &str, encoding: &Encoding) {
    match decode::MsgKind::from_type_name(type_name) {
        Some(decode::MsgKind::Imu) => {
            let _ = decode::decode_imu(data, type_name, encoding);
        }
        Some(_) => {
            let _ = decode::decode_lidar(data, type_name, encoding, SensorId(0));
        }
        None => {}
    }
}

/// Everything a bag at `path` can be put through.
pub fn exercise_bag(path: &Path) {
    let Ok(src) = bag::open(path) else {
        return;
    };
    let _ = src.format();
    let _ = src.warnings();
    let all: Vec<usize> = (0..src.topics().len()).collect();
    for t in src.topics() {
        let _ = t.rate_hz();
    }
    for m in src.messages(&all) {
        let Ok(m) = m else { break };
        if let Some(t) = src.topics().get(m.topic) {
            decode_payload(&m.data, &t.type_name, &t.encoding);
        }
    }
    // Per-topic reads (another block selection and merge order).
    for i in all {
        for m in src.messages(&[i]) {
            if m.is_err() {
                break;
            }
        }
    }
    let _ = bag::roles::detect(src.as_ref());
    drop(src);
    let mut reporter = Reporter::new();
    if let Ok(stream) = SensorStream::open(path, None, &RoleOverrides::default(), &mut reporter) {
        let _ = stream.accel_unit(50);
        let mut r = Reporter::new();
        for m in stream.iter(&mut r) {
            if m.is_err() {
                break;
            }
        }
    }
}

/// Split a decoder input: the first byte picks the wire encoding, the rest is the payload.
pub fn encoding_and_payload(data: &[u8]) -> Option<(Encoding, &[u8])> {
    let (&sel, rest) = data.split_first()?;
    let enc = if sel & 1 == 0 {
        Encoding::Cdr
    } else {
        Encoding::Ros1
    };
    Some((enc, rest))
}
