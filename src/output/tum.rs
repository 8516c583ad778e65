//! TUM trajectory writer: `stamp tx ty tz qx qy qz qw` per line, readable by evo without
//! warnings. Stamps have nanosecond precision (9 decimals, exact from the integer stamp),
//! positions 9 decimals (nanometres), quaternions in Rust's shortest round-trip form (full f64
//! precision), `w ≥ 0`.

use super::atomic;
use crate::geom::pose::{Pose, quat_xyzw};
use crate::time::Stamp;
use crate::{Error, Result};
use std::io::Write;
use std::path::Path;

/// One TUM line for `world_from_body` at `t`, without the newline.
pub fn format_line(t: Stamp, pose: &Pose) -> String {
    let p = pose.translation.vector;
    let [qx, qy, qz, qw] = quat_xyzw(pose);
    format!("{t} {:.9} {:.9} {:.9} {qx} {qy} {qz} {qw}", p.x, p.y, p.z)
}

/// Writes `poses` (`world_from_body` at each stamp) to `path` atomically. Stamps must be
/// strictly increasing (evo warns about and slows down on unsorted files).
pub fn write(path: &Path, poses: &[(Stamp, Pose)]) -> Result<()> {
    if let Some(w) = poses.windows(2).find(|w| w[1].0 <= w[0].0) {
        return Err(Error::Output {
            path: path.to_path_buf(),
            message: format!("stamps not increasing: {} then {}", w[0].0, w[1].0),
        });
    }
    atomic::write_with(path, |w| {
        writeln!(w, "# timestamp tx ty tz qx qy qz qw").map_err(|e| Error::io(path, e))?;
        for (t, pose) in poses {
            writeln!(w, "{}", format_line(*t, pose)).map_err(|e| Error::io(path, e))?;
        }
        Ok(())
    })
}
