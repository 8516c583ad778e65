//! Output writers used by `mmslam run` and `mmslam eval`: TUM trajectories, binary PLY and
//! LAS 1.4 / LAZ maps. Every file goes through [`atomic`] (temporary file + rename), every
//! writer streams the data it is given (no second copy of a cloud) and is deterministic: the same
//! input gives the same bytes.

pub mod atomic;
pub mod las;
pub mod ply;
pub mod run;
pub mod tum;

use crate::time::Stamp;
use crate::{Error, Result};
use std::path::Path;

/// A map point cloud as a struct of arrays, all of equal length: world positions (metres),
/// intensity as the sensor reported it, the measurement time and the sensor id (`SensorId.0`).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct MapCloud {
    pub positions: Vec<[f64; 3]>,
    pub intensity: Vec<f32>,
    pub time: Vec<Stamp>,
    pub sensor: Vec<u8>,
}

impl MapCloud {
    pub fn len(&self) -> usize {
        self.positions.len()
    }

    pub fn is_empty(&self) -> bool {
        self.positions.is_empty()
    }

    /// Appends one point.
    pub fn push(&mut self, position: [f64; 3], intensity: f32, time: Stamp, sensor: u8) {
        self.positions.push(position);
        self.intensity.push(intensity);
        self.time.push(time);
        self.sensor.push(sensor);
    }

    /// Checks that the arrays have one length, so writers can zip them.
    pub fn check(&self, path: &Path) -> Result<()> {
        let n = self.positions.len();
        if self.intensity.len() != n || self.time.len() != n || self.sensor.len() != n {
            return Err(Error::Output {
                path: path.to_path_buf(),
                message: format!(
                    "cloud arrays differ in length: {} positions, {} intensities, {} times, {} \
                     sensor ids",
                    n,
                    self.intensity.len(),
                    self.time.len(),
                    self.sensor.len()
                ),
            });
        }
        Ok(())
    }

    /// Iterates `(position, intensity, time, sensor)` (after [`MapCloud::check`]).
    pub fn iter(&self) -> impl Iterator<Item = ([f64; 3], f32, Stamp, u8)> + '_ {
        self.positions
            .iter()
            .zip(&self.intensity)
            .zip(&self.time)
            .zip(&self.sensor)
            .map(|(((p, i), t), s)| (*p, *i, *t, *s))
    }
}
