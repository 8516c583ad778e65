//! Writes everything `mmslam run` produces into the output directory: `trajectory.tum`,
//! `map.ply`, `map.laz`, with `[map] per_sensor` also `map_<lidar>.ply` / `.laz` per LiDAR, and
//! `run.json` (effective config and rig, mmslam version, input digest, per-sweep facts,
//! warnings, and — unless disabled — wall-clock timings). Each file is written atomically;
//! nothing is written when the run failed. Maps are rendered one at a time from the spilled
//! keyframe clouds, so only one rendered map is in memory.

use crate::bag::MessageSource;
use crate::config::Config;
use crate::error::{Error, Result};
use crate::pipeline::report::{StageTimings, Stopwatch};
use crate::pipeline::{RunOptions, RunOutput};
use crate::report::Reporter;
use serde_json::json;
use std::path::{Path, PathBuf};

/// What `run.json` says about the run besides its results.
pub struct RunContext<'a> {
    pub input: &'a Path,
    /// Of `input` ([`input_digest`], or the same digest of the run's own reads).
    pub input_digest: &'a InputDigest,
    pub source: &'a dyn MessageSource,
    pub config: &'a Config,
    pub options: &'a RunOptions,
    pub reporter: &'a Reporter,
    /// Include wall-clock timings (the only non-deterministic content of `run.json`).
    pub with_timings: bool,
}

/// Writes all outputs; returns the paths written.
pub fn write_all(dir: &Path, output: &RunOutput, ctx: &RunContext<'_>) -> Result<Vec<PathBuf>> {
    let mut clock = Stopwatch::start();
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    let traj = dir.join("trajectory.tum");
    super::tum::write(&traj, &output.trajectory)?;
    let mut written = vec![traj];
    let mut per_sensor = Vec::new();
    if output.map.params().per_sensor {
        for lidar in &output.rig.lidars {
            let cloud = output.map.render(Some(lidar.id.0))?;
            let stem = format!("map_{}", file_safe(&lidar.name));
            written.extend(write_map(dir, &stem, &cloud)?);
            per_sensor.push(
                json!({"sensor": lidar.name, "id": lidar.id.0, "file_stem": stem,
                                   "points": cloud.len()}),
            );
        }
    }
    let mut step = Stopwatch::start();
    let cloud = output.map.render(None)?;
    let render_s = step.lap();
    // The map files are written (one thread) while its quality is measured (the others).
    let (maps, quality) = rayon::join(
        || timed(|| write_map(dir, "map", &cloud)),
        || {
            timed(|| {
                crate::eval::map_quality::map_quality(&cloud.positions, &ctx.config.map_quality)
            })
        },
    );
    let (maps, write_s) = maps?;
    let (quality, quality_s) = quality?;
    tracing::debug!(
        "output: map of {} points rendered in {render_s:.3} s; map files {write_s:.3} s beside \
         map quality {quality_s:.3} s, {:.3} s together",
        cloud.len(),
        step.lap()
    );
    written.extend(maps);
    let report = dir.join("run.json");
    let mut doc = run_json(output, ctx, cloud.len())?;
    if output.map.params().per_sensor {
        doc["per_sensor_maps"] = serde_json::Value::Array(per_sensor);
    }
    doc["map_quality"] = serde_json::to_value(&quality).map_err(|e| Error::Output {
        path: report.clone(),
        message: e.to_string(),
    })?;
    if ctx.with_timings {
        // The output stage so far: map rendering, map files, map quality, the run report.
        doc["timings"] = timings_json(output, clock.lap());
    }
    let text = serde_json::to_string_pretty(&doc).map_err(|e| Error::Output {
        path: report.clone(),
        message: e.to_string(),
    })?;
    super::atomic::write_bytes(&report, format!("{text}\n").as_bytes())?;
    written.push(report);
    Ok(written)
}

/// Writes `<stem>.ply` and `<stem>.laz` side by side (the PLY is one sequential write; the LAZ
/// compresses its chunks on the other threads); returns both paths.
fn write_map(dir: &Path, stem: &str, cloud: &super::MapCloud) -> Result<Vec<PathBuf>> {
    let ply = dir.join(format!("{stem}.ply"));
    let laz = dir.join(format!("{stem}.laz"));
    let (p, l) = rayon::join(
        || timed(|| super::ply::write(&ply, cloud)),
        || timed(|| super::las::write(&laz, cloud)),
    );
    // (errors first: the arguments of a disabled `debug!` are not evaluated)
    let (((), ply_s), ((), laz_s)) = (p?, l?);
    tracing::debug!("output: {stem}.ply {ply_s:.3} s beside {stem}.laz {laz_s:.3} s");
    Ok(vec![ply, laz])
}

/// `f`'s result and how long it took (s), for the output stage's debug log.
fn timed<T>(f: impl FnOnce() -> Result<T>) -> Result<(T, f64)> {
    let mut clock = Stopwatch::start();
    f().map(|v| (v, clock.lap()))
}

/// A rig name as a file-name part: ASCII letters, digits, `-` and `_` kept, others `_`.
fn file_safe(name: &str) -> String {
    name.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                c
            } else {
                '_'
            }
        })
        .collect()
}

fn run_json(
    output: &RunOutput,
    ctx: &RunContext<'_>,
    map_points: usize,
) -> Result<serde_json::Value> {
    let suppressed: Vec<serde_json::Value> = ctx
        .reporter
        .suppressed()
        .iter()
        .map(|((kind, source), n)| json!({"kind": kind, "source": source, "count": n}))
        .collect();
    Ok(json!({
        "mmslam_version": env!("CARGO_PKG_VERSION"),
        "input": {
            "path": ctx.input.display().to_string(),
            "format": ctx.source.format(),
            "bytes": ctx.input_digest.bytes,
            "blake3": ctx.input_digest.blake3,
            "topics": ctx.source.topics(),
        },
        "options": {
            "lidars": ctx.options.lidars,
            "no_imu": ctx.options.no_imu,
            "max_sweeps": ctx.options.max_sweeps,
            "no_loops": ctx.options.no_loops,
        },
        "rig": output.rig.to_toml_string(),
        "config": ctx.config,
        "status": output.status,
        "map_points": map_points,
        "warnings": ctx.reporter.warnings(),
        "suppressed_warnings": suppressed,
        "loops": output.loops,
        "frames": output.frames,
    }))
}

/// Stage times and rates of the run; `output_s` is the output stage (after the run, on the
/// main thread, so not in `wall_s`, which the per-sweep rates use).
fn timings_json(output: &RunOutput, output_s: f64) -> serde_json::Value {
    let t = StageTimings {
        output_s,
        ..output.timings
    };
    let busy = t.busy_s();
    let n = output.frames.len().max(1) as f64;
    let span = match (output.trajectory.first(), output.trajectory.last()) {
        (Some(a), Some(b)) => b.0.secs_since(a.0),
        _ => 0.0,
    };
    let wall = output.wall_s;
    json!({
        "stages_s": &t,
        "total_s": busy,
        "wall_s": wall,
        "ms_per_sweep": wall * 1e3 / n,
        "sweeps_per_second": if wall > 0.0 { n / wall } else { 0.0 },
        "realtime_factor": if wall > 0.0 { span / wall } else { 0.0 },
    })
}

/// Size and BLAKE3 digest of a run's input (`run.json` `input`).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct InputDigest {
    pub bytes: u64,
    pub blake3: String,
}

/// Size and BLAKE3 digest of the input: of its `files` one after the other, the bag's own
/// files ([`crate::bag::MessageSource::files`]: the file, or a bag folder's `metadata.yaml` and
/// storage files in name order, not whatever else the folder holds). BLAKE3 rather than
/// SHA-256: about 10x less CPU on machines without SHA instructions, where hashing a 0.5 GB
/// bag cost as much as 2 ms per sweep. One thread: `mmslam run` computes it so for a bag
/// folder, on a thread of its own while the bag is processed; a single-file bag it digests
/// from the reads of the run itself (`MessageSource::start_digest`), the same digest.
pub fn input_digest(files: &[PathBuf]) -> Result<InputDigest> {
    let mut hasher = blake3::Hasher::new();
    let mut bytes = 0u64;
    for f in files {
        let mut file = std::fs::File::open(f).map_err(|e| Error::io(f, e))?;
        bytes +=
            crate::io::hash_from(&mut hasher, &mut file, u64::MAX).map_err(|e| Error::io(f, e))?;
    }
    Ok(InputDigest {
        bytes,
        blake3: hasher.finalize().to_hex().to_string(),
    })
}

#[cfg(test)]
mod tests {
    use super::input_digest;

    #[test]
    #[allow(clippy::unwrap_used)] // tests may unwrap
    fn digest_is_plain_blake3_across_read_buffers() {
        let dir = tempfile::tempdir().unwrap();
        let empty = dir.path().join("empty.bin");
        std::fs::write(&empty, b"").unwrap();
        // The published BLAKE3 digest of the empty input.
        let d = input_digest(std::slice::from_ref(&empty)).unwrap();
        assert_eq!(d.bytes, 0);
        assert_eq!(
            d.blake3,
            "af1349b9f5f9a1a6a0404dea36dcc9499bcb25c9adc112b7cc9a93cae41f3262"
        );
        // Many reads, not a multiple of the buffer: the digest over chunked reads equals the
        // one-shot hash.
        let data: Vec<u8> = (0..(9u32 << 20) + 12345)
            .map(|i| (i.wrapping_mul(2654435761) >> 13) as u8)
            .collect();
        let big = dir.path().join("big.bin");
        std::fs::write(&big, &data).unwrap();
        let d = input_digest(std::slice::from_ref(&big)).unwrap();
        assert_eq!(d.bytes, data.len() as u64);
        assert_eq!(d.blake3, blake3::hash(&data).to_hex().to_string());
    }
}
