//! The library's error type. I/O-facing variants carry the file (and where known the topic and
//! the byte offset or time) so a user can find the bad spot.

use std::path::PathBuf;

pub type Result<T, E = Error> = std::result::Result<T, E>;

#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// Carries the OS error in its message (not as a `source`, so anyhow chains do not print
    /// it twice).
    #[error("{path}: {err}")]
    Io { path: PathBuf, err: std::io::Error },
    /// A container (MCAP, ROS 1 bag, ROS 2 bag) could not be read.
    #[error("{path}: {message}")]
    Bag { path: PathBuf, message: String },
    /// A message payload could not be decoded.
    #[error("{path}: topic {topic} at {time}: {message}")]
    Decode {
        path: PathBuf,
        topic: String,
        time: crate::time::Stamp,
        message: String,
    },
    /// Rig file or calibration problem.
    #[error("calibration: {0}")]
    Calib(String),
    /// Configuration file or option problem.
    #[error("config: {0}")]
    Config(String),
    /// The job cannot be done with the given input (no IMU, no LiDAR, ...).
    #[error("{0}")]
    Input(String),
    /// Writing an output failed.
    #[error("output {path}: {message}")]
    Output { path: PathBuf, message: String },
    /// Evaluation problem (association, degenerate alignment, ...).
    #[error("eval: {0}")]
    Eval(String),
    /// A bug: a worker thread of the run panicked.
    #[error("internal error: {0}")]
    Internal(String),
}

impl Error {
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Error::Io {
            path: path.into(),
            err: source,
        }
    }
}
