//! `mmslam run BAG --out DIR`: trajectory, map and run report from a recording.

use anyhow::{Context, Result};
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use mmslam::bag::{RoleOverrides, SensorStream};
use mmslam::calib::Rig;
use mmslam::config::Config;
use mmslam::output::run::InputDigest;
use mmslam::pipeline::{self, RunOptions};
use mmslam::report::Reporter;
use std::path::{Path, PathBuf};

#[derive(Args, Debug)]
pub struct RunArgs {
    /// MCAP file, ROS 1 .bag, ROS 2 bag folder or .db3 file.
    pub bag: PathBuf,
    /// Output directory (created if needed): trajectory.tum, map.ply, map.laz, run.json.
    #[arg(long)]
    pub out: PathBuf,
    /// Rig file (extrinsics, time offsets, IMU units and noise). Without it, topics are
    /// detected and identity extrinsics are assumed (a warning says so).
    #[arg(long)]
    pub rig: Option<PathBuf>,
    /// Configuration file (`mmslam config print-default` shows every key with a default).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Comma-separated rig names of the LiDARs to use (default: all), e.g. `velodyne`.
    #[arg(long, value_delimiter = ',')]
    pub lidars: Option<Vec<String>>,
    /// Ignore the IMU (LiDAR-only, constant-velocity motion model).
    #[arg(long)]
    pub no_imu: bool,
    /// Stop after this many sweeps.
    #[arg(long)]
    pub max_sweeps: Option<usize>,
    /// No loop closure (odometry and mapping only, as in the paper's Table II).
    #[arg(long)]
    pub no_loops: bool,
    /// Leave wall-clock timings out of run.json, so that it is byte-identical between runs.
    #[arg(long)]
    pub no_timings: bool,
    /// Worker threads (default: all cores). Results do not depend on it.
    #[arg(long)]
    pub threads: Option<usize>,
    /// Topic of a spinning LiDAR (replaces detection; repeatable).
    #[arg(long)]
    pub spinning: Vec<String>,
    /// Topic of a solid-state LiDAR (replaces detection; repeatable).
    #[arg(long)]
    pub solid_state: Vec<String>,
    /// Topic of the IMU (replaces detection).
    #[arg(long)]
    pub imu: Option<String>,
}

pub fn run(args: &RunArgs) -> Result<()> {
    crate::threads::init(args.threads)?;
    let config = match &args.config {
        Some(p) => Config::load(p)?,
        None => Config::default(),
    };
    let rig = args.rig.as_deref().map(Rig::load).transpose()?;
    let overrides = RoleOverrides {
        spinning: args.spinning.clone(),
        solid_state: args.solid_state.clone(),
        imu: args.imu.clone(),
    };
    let mut reporter = Reporter::new();
    let stream = SensorStream::open(&args.bag, rig.as_ref(), &overrides, &mut reporter)?;
    let options = RunOptions {
        lidars: args.lidars.clone(),
        no_imu: args.no_imu,
        max_sweeps: args.max_sweeps,
        no_loops: args.no_loops,
    };
    // The input digest for run.json: of the bytes the run reads (a single-file bag, read in
    // order), else of the bag's files read beside the run on a thread of its own (the bag is
    // streamed twice).
    let bag_files = stream.source().files();
    let digest = if stream.source().start_digest()? {
        None
    } else {
        let files = bag_files.clone();
        Some(std::thread::spawn(move || {
            mmslam::output::run::input_digest(&files)
        }))
    };
    let bar = progress_bar();
    let output = pipeline::run(&stream, &config, &options, &mut reporter, &mut |f| {
        bar.set_position((f.clamp(0.0, 1.0) * 1000.0) as u64);
    })?;
    bar.finish_and_clear();
    if output.frames.is_empty() {
        let topics: Vec<&str> = output.rig.lidars.iter().map(|l| l.topic.as_str()).collect();
        anyhow::bail!(
            "{}: no complete sweep from the LiDAR topics ({}): nothing to write into {}",
            args.bag.display(),
            topics.join(", "),
            args.out.display()
        );
    }
    let input_digest = match digest {
        Some(thread) => thread
            .join()
            .map_err(|_| anyhow::anyhow!("internal error: the input digest thread panicked"))??,
        None => match stream.source().finish_digest()? {
            Some((bytes, blake3)) => InputDigest { bytes, blake3 },
            None => mmslam::output::run::input_digest(&bag_files)?,
        },
    };
    let written = mmslam::output::run::write_all(
        &args.out,
        &output,
        &mmslam::output::run::RunContext {
            input: &args.bag,
            input_digest: &input_digest,
            source: stream.source(),
            config: &config,
            options: &options,
            reporter: &reporter,
            with_timings: !args.no_timings,
        },
    )
    .with_context(|| format!("writing outputs into {}", args.out.display()))?;
    print_summary(&args.out, &output, &written);
    Ok(())
}

fn progress_bar() -> ProgressBar {
    let bar = ProgressBar::new(1000);
    if let Ok(style) = ProgressStyle::with_template("{bar:40} {percent:>3}% {elapsed} (eta {eta})")
    {
        bar.set_style(style);
    }
    bar
}

fn print_summary(out: &Path, output: &pipeline::RunOutput, written: &[PathBuf]) {
    let s = &output.status;
    println!(
        "{} sweeps, {} keyframes, {} degenerate, {} lost, {} bad solid-state frames: {}",
        s.sweeps, s.keyframes, s.degenerate_sweeps, s.lost_sweeps, s.bad_frames, s.verdict
    );
    let names: Vec<String> = written
        .iter()
        .filter_map(|p| p.file_name().map(|n| n.to_string_lossy().into_owned()))
        .collect();
    println!("wrote {} into {}", names.join(", "), out.display());
}
