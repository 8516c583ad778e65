//! `mmslam.toml`: algorithm tuning, one section per stage. Each stage owns its `Params` struct and
//! its defaults (`Default` impl); this module only composes, loads and validates them.
//! Rig facts (extrinsics, offsets, IMU noise) live in `rig.toml`, run options on the CLI.

use crate::deskew::DeskewParams;
use crate::error::{Error, Result};
use crate::eval::map_quality::MapQualityParams;
use crate::features::FeatureParams;
use crate::graph::{GraphParams, LoopParams};
use crate::imu::ImuInitParams;
use crate::keyframe::KeyframeParams;
use crate::merge::MergeParams;
use crate::odometry::{LocalMapParams, OdometryParams, ScanToMapParams, WindowParams};
use crate::pipeline::mapping::MapParams;
use crate::sync::SyncParams;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// The whole configuration. Unknown keys anywhere are errors that name the key.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Config {
    pub sync: SyncParams,
    pub imu_init: ImuInitParams,
    pub deskew: DeskewParams,
    pub features: FeatureParams,
    pub merge: MergeParams,
    pub odometry: OdometryParams,
    pub scan_to_map: ScanToMapParams,
    pub window: WindowParams,
    pub local_map: LocalMapParams,
    pub keyframes: KeyframeParams,
    pub map: MapParams,
    pub loops: LoopParams,
    pub graph: GraphParams,
    pub map_quality: MapQualityParams,
}

impl Config {
    pub fn load(path: &Path) -> Result<Config> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        Config::from_toml_str(&text).map_err(|e| Error::Config(format!("{}: {e}", path.display())))
    }

    pub fn from_toml_str(text: &str) -> Result<Config> {
        let cfg: Config = toml::from_str(text).map_err(|e| Error::Config(e.to_string()))?;
        cfg.validate()?;
        Ok(cfg)
    }

    /// The configuration as TOML (what `mmslam config print-default` prints).
    pub fn to_toml_string(&self) -> Result<String> {
        toml::to_string(self).map_err(|e| Error::Config(e.to_string()))
    }

    /// Range checks that serde cannot express.
    pub fn validate(&self) -> Result<()> {
        let mut positive = vec![
            ("sync.max_latency_s", self.sync.max_latency_s),
            ("sync.nominal_sweep_s", self.sync.nominal_sweep_s),
            ("sync.dropout_s", self.sync.dropout_s),
            ("deskew.table_step_s", self.deskew.table_step_s),
            (
                "keyframes.min_translation_m",
                self.keyframes.min_translation_m,
            ),
            (
                "keyframes.min_rotation_rad",
                self.keyframes.min_rotation_rad,
            ),
            ("keyframes.max_interval_s", self.keyframes.max_interval_s),
            ("loops.voxel_m", self.loops.voxel_m),
            ("loops.overlap_distance_m", self.loops.overlap_distance_m),
            (
                "graph.odometry_sigma_rot_rad",
                self.graph.odometry_sigma_rot_rad,
            ),
            (
                "graph.odometry_sigma_trans_m",
                self.graph.odometry_sigma_trans_m,
            ),
            ("graph.loop_sigma_rot_rad", self.graph.loop_sigma_rot_rad),
            ("graph.loop_sigma_trans_m", self.graph.loop_sigma_trans_m),
            ("window.max_corr_dist_m", self.window.max_corr_dist_m),
            ("window.lidar_huber_sigmas", self.window.lidar_huber_sigmas),
            ("window.lidar_gate_sigmas", self.window.lidar_gate_sigmas),
            ("window.lidar_gate_min_m", self.window.lidar_gate_min_m),
            (
                "window.first_rotation_sigma_rad",
                self.window.first_rotation_sigma_rad,
            ),
            (
                "window.first_position_sigma_m",
                self.window.first_position_sigma_m,
            ),
            (
                "window.first_velocity_sigma_m_s",
                self.window.first_velocity_sigma_m_s,
            ),
            (
                "window.first_gyro_bias_sigma_rad_s",
                self.window.first_gyro_bias_sigma_rad_s,
            ),
            (
                "window.first_accel_bias_sigma_m_s2",
                self.window.first_accel_bias_sigma_m_s2,
            ),
        ];
        if let Some(v) = self.window.lidar_sigma_m {
            positive.push(("window.lidar_sigma_m", v));
        }
        let non_negative = [
            (
                "window.lidar_bearing_sigma_rad",
                self.window.lidar_bearing_sigma_rad,
            ),
            (
                "keyframes.constrained_min_eigenvalue",
                self.keyframes.constrained_min_eigenvalue,
            ),
        ];
        for (key, v) in non_negative {
            if !(v.is_finite() && v >= 0.0) {
                return Err(Error::Config(format!(
                    "{key} = {v} must be zero or positive"
                )));
            }
        }
        for (key, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err(Error::Config(format!(
                    "{key} = {v} must be a positive number"
                )));
            }
        }
        let max_lag = crate::deskew::MAX_STATE_LAG_SWEEPS;
        if self.deskew.state_lag_sweeps > max_lag {
            return Err(Error::Config(format!(
                "deskew.state_lag_sweeps = {} must be at most {max_lag}",
                self.deskew.state_lag_sweeps
            )));
        }
        let kf = &self.keyframes;
        if kf.constrained_translation_m.is_nan()
            || kf.constrained_translation_m < kf.min_translation_m
        {
            return Err(Error::Config(format!(
                "keyframes.constrained_translation_m = {} must be at least \
                 keyframes.min_translation_m = {}",
                kf.constrained_translation_m, kf.min_translation_m
            )));
        }
        if self.window.size < 2 {
            return Err(Error::Config(format!(
                "window.size = {} must be at least 2 keyframes",
                self.window.size
            )));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_roundtrips_through_toml() {
        let text = Config::default().to_toml_string().unwrap();
        assert_eq!(Config::from_toml_str(&text).unwrap(), Config::default());
    }

    #[test]
    fn a_deskew_lag_beyond_the_limit_is_rejected_by_name() {
        let mut c = Config::default();
        c.deskew.state_lag_sweeps = crate::deskew::MAX_STATE_LAG_SWEEPS;
        assert!(c.validate().is_ok());
        c.deskew.state_lag_sweeps += 1;
        let err = c.validate().unwrap_err().to_string();
        assert!(err.contains("deskew.state_lag_sweeps"), "{err}");
    }

    #[test]
    fn a_constrained_keyframe_spacing_below_the_minimum_is_rejected_by_name() {
        let mut c = Config::default();
        c.keyframes.constrained_translation_m = c.keyframes.min_translation_m;
        assert!(c.validate().is_ok());
        c.keyframes.constrained_translation_m = 0.5 * c.keyframes.min_translation_m;
        let err = c.validate().unwrap_err().to_string();
        assert!(err.contains("keyframes.constrained_translation_m"), "{err}");
        c.keyframes.constrained_translation_m = f64::NAN;
        assert!(c.validate().is_err());
        let mut c = Config::default();
        c.keyframes.constrained_min_eigenvalue = -0.01;
        let err = c.validate().unwrap_err().to_string();
        assert!(
            err.contains("keyframes.constrained_min_eigenvalue"),
            "{err}"
        );
    }

    #[test]
    fn unknown_key_is_named() {
        let err = Config::from_toml_str("[sync]\nmax_latency = 1.0\n").unwrap_err();
        assert!(err.to_string().contains("max_latency"), "{err}");
        let err = Config::from_toml_str("[sync]\nmax_latency_s = -1.0\n").unwrap_err();
        assert!(err.to_string().contains("sync.max_latency_s"), "{err}");
    }

    #[test]
    fn odometry_mode_and_window_keys_parse() {
        let cfg = Config::from_toml_str("[odometry]\nmode = \"scan_to_map\"\n[window]\nsize = 7\n")
            .unwrap();
        assert_eq!(cfg.odometry.mode, crate::odometry::OdometryMode::ScanToMap);
        assert_eq!(cfg.window.size, 7);
        assert_eq!(
            Config::default().odometry.mode,
            crate::odometry::OdometryMode::ScanToMap
        );
        let err = Config::from_toml_str("[window]\nsize = 1\n").unwrap_err();
        assert!(err.to_string().contains("window.size"), "{err}");
        let err = Config::from_toml_str("[window]\nlidar_sigma_m = 0.0\n").unwrap_err();
        assert!(err.to_string().contains("window.lidar_sigma_m"), "{err}");
    }
}
