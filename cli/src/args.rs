//! Subcommands and their flags.

use clap::{Parser, Subcommand};
use std::process::ExitCode;

/// The job failed (bad input, nothing to do, I/O error).
pub const EXIT_FAILURE: u8 = 1;

#[derive(Parser, Debug)]
#[command(
    name = "mmslam",
    version,
    about = "Multi-LiDAR-inertial odometry and mapping from recorded bags"
)]
pub struct Cli {
    /// More log output (-v debug, -vv trace). RUST_LOG overrides.
    #[arg(short, long, action = clap::ArgAction::Count, global = true)]
    pub verbose: u8,
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Subcommand, Debug)]
pub enum Command {
    /// List a bag's topics (types, encodings, counts, rates, time span) and detected roles.
    Topics(crate::cmd_topics::TopicsArgs),
    /// Evaluate estimated trajectories against a ground truth (APE, RPE, end-to-end; agrees
    /// with evo). Exit codes: 0 ok, 1 error, 3 a --max-* bound was crossed.
    Eval(crate::cmd_eval::EvalArgs),
    /// Estimate the trajectory and build the map: writes trajectory.tum, map.ply, map.laz and
    /// run.json into --out.
    Run(crate::cmd_run::RunArgs),
    /// Calibrate LiDAR extrinsics and clock offsets from a recording (still, then moving) and
    /// write a rig file. A calibration that fails its checks is refused (exit 1, no file).
    Calibrate(crate::cmd_calibrate::CalibrateArgs),
    /// Print the default configuration.
    Config {
        #[command(subcommand)]
        action: ConfigAction,
    },
}

#[derive(Subcommand, Debug)]
pub enum ConfigAction {
    /// Print the default configuration (TOML).
    PrintDefault,
}

pub fn dispatch(cli: Cli) -> anyhow::Result<ExitCode> {
    match cli.command {
        Command::Topics(args) => {
            crate::cmd_topics::run(&args)?;
            Ok(ExitCode::SUCCESS)
        }
        Command::Eval(args) => crate::cmd_eval::run(&args),
        Command::Run(args) => {
            crate::cmd_run::run(&args)?;
            Ok(ExitCode::SUCCESS)
        }
        Command::Calibrate(args) => {
            crate::cmd_calibrate::run(&args)?;
            Ok(ExitCode::SUCCESS)
        }
        Command::Config {
            action: ConfigAction::PrintDefault,
        } => {
            let text = mmslam::config::Config::default().to_toml_string()?;
            println!(
                "# mmslam default configuration: every key that has a default value; not listed, as\n\
                 # it is unset by default: [window] lidar_sigma_m (each sensor's range noise from the\n\
                 # rig; set, one sigma in metres for all)\n"
            );
            print!("{text}");
            Ok(ExitCode::SUCCESS)
        }
    }
}
