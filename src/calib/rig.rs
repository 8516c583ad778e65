//! `rig.toml`: one `[sensors.NAME]` table per sensor.
//!
//! ```toml
//! [sensors.imu]
//! topic = "/livox/imu"
//! kind = "imu"
//! time_offset_s = 0.0
//! body_from_sensor = { translation = [0.0, 0.0, 0.0], rotation_xyzw = [0.0, 0.0, 0.0, 1.0] }
//! accel_unit = "g"
//! gravity_m_s2 = 9.80665
//! gyro_noise_density = 2.4e-4
//! accel_noise_density = 1.7e-3
//! gyro_random_walk = 2.0e-5
//! accel_random_walk = 3.0e-4
//! rate_hz = 200.0
//!
//! [sensors.velodyne]
//! topic = "/velodyne_points"
//! kind = "spinning"
//! time_offset_s = 0.0
//! body_from_sensor = { translation = [0.05, 0.02, 0.07], rotation_xyzw = [0.0, 0.0, 0.0, 1.0] }
//! ```
//!
//! The body frame is the IMU frame. `time_offset_s` maps a sensor's stamps into the IMU clock:
//! `t_imu = t_sensor + time_offset_s`.

use crate::error::{Error, Result};
use crate::geom::Pose;
use crate::geom::pose::{pose_from_xyz_quat_xyzw, quat_xyzw, translation};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;

/// Index of a LiDAR in [`Rig::lidars`]; stored per point to keep provenance.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
pub struct SensorId(pub u8);

/// How a LiDAR scans; picks the feature-extraction strategy.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LidarKind {
    /// Rotating multi-beam LiDAR (Velodyne, Ouster, Hesai): rings, 360 degrees.
    Spinning,
    /// Solid-state, non-repetitive LiDAR (Livox): lines, narrow field of view.
    SolidState,
}

impl LidarKind {
    /// Range noise (1 sigma, m) of a LiDAR whose rig entry gives no `range_sigma_m`: the
    /// datasheet accuracy of the sensors mmslam was built for, Velodyne VLP-16 (+-3 cm) and
    /// Livox Horizon (+-2 cm); the simulator uses the same.
    pub fn default_range_sigma_m(self) -> f64 {
        match self {
            LidarKind::Spinning => 0.03,
            LidarKind::SolidState => 0.02,
        }
    }
}

/// Unit of the IMU's `linear_acceleration`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum AccelUnit {
    /// Standard gravities (the Livox built-in IMU).
    #[serde(rename = "g")]
    G,
    #[serde(rename = "m/s^2")]
    MetersPerSecond2,
    /// Decide from the stationary norm (about 1 means g, about 9.8 means m/s^2).
    #[serde(rename = "auto")]
    Auto,
}

/// Continuous-time IMU noise (Kalibr convention).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ImuNoise {
    /// rad/s/sqrt(Hz)
    pub gyro_noise_density: f64,
    /// m/s^2/sqrt(Hz)
    pub accel_noise_density: f64,
    /// rad/s^2/sqrt(Hz)
    pub gyro_random_walk: f64,
    /// m/s^3/sqrt(Hz)
    pub accel_random_walk: f64,
}

#[derive(Clone, Debug, PartialEq)]
pub struct ImuCalib {
    pub name: String,
    pub topic: String,
    pub time_offset_s: f64,
    pub body_from_imu: Pose,
    pub accel_unit: AccelUnit,
    pub gravity_m_s2: f64,
    pub noise: ImuNoise,
    pub rate_hz: f64,
}

#[derive(Clone, Debug, PartialEq)]
pub struct LidarCalib {
    pub id: SensorId,
    pub name: String,
    pub topic: String,
    pub kind: LidarKind,
    pub time_offset_s: f64,
    pub body_from_lidar: Pose,
    /// Range noise of one return, 1 sigma (m): the rig's `range_sigma_m`, else
    /// [`LidarKind::default_range_sigma_m`]. The sliding window weighs this sensor's point
    /// residuals by it (`odometry::window`).
    pub range_sigma_m: f64,
}

/// The validated rig. LiDARs are ordered by name, so `SensorId`s are stable.
#[derive(Clone, Debug, PartialEq)]
pub struct Rig {
    pub imu: Option<ImuCalib>,
    pub lidars: Vec<LidarCalib>,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
enum SensorKindEntry {
    Imu,
    Spinning,
    SolidState,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct PoseEntry {
    translation: [f64; 3],
    rotation_xyzw: [f64; 4],
}

#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct SensorEntry {
    topic: String,
    kind: SensorKindEntry,
    #[serde(default)]
    time_offset_s: f64,
    body_from_sensor: PoseEntry,
    accel_unit: Option<AccelUnit>,
    gravity_m_s2: Option<f64>,
    gyro_noise_density: Option<f64>,
    accel_noise_density: Option<f64>,
    gyro_random_walk: Option<f64>,
    accel_random_walk: Option<f64>,
    rate_hz: Option<f64>,
    range_sigma_m: Option<f64>,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct RigFile {
    sensors: BTreeMap<String, SensorEntry>,
}

/// Default IMU noise when a rig omits it: BMI088-class MEMS figures inflated by ~3x for
/// unmodelled effects (the same numbers the simulator documents for its IMU).
pub const DEFAULT_IMU_NOISE: ImuNoise = ImuNoise {
    gyro_noise_density: 2.5e-4 * 3.0,
    accel_noise_density: 1.8e-3 * 3.0,
    gyro_random_walk: 2.0e-5 * 3.0,
    accel_random_walk: 3.0e-4 * 3.0,
};
/// Standard gravity, m/s^2.
pub const STANDARD_GRAVITY_M_S2: f64 = 9.80665;

impl Rig {
    /// Reads and validates a rig file.
    pub fn load(path: &Path) -> Result<Rig> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        Rig::from_toml_str(&text).map_err(|e| Error::Calib(format!("{}: {e}", path.display())))
    }

    pub fn from_toml_str(text: &str) -> Result<Rig> {
        let file: RigFile = toml::from_str(text).map_err(|e| Error::Calib(e.to_string()))?;
        let mut imu = None;
        let mut lidars = Vec::new();
        for (name, e) in file.sensors {
            let pose = pose_entry_to_pose(&name, &e.body_from_sensor)?;
            if !e.time_offset_s.is_finite() || e.time_offset_s.abs() > 10.0 {
                return Err(Error::Calib(format!(
                    "sensors.{name}.time_offset_s = {} is not a plausible clock offset (|offset| <= 10 s)",
                    e.time_offset_s
                )));
            }
            match e.kind {
                SensorKindEntry::Imu => {
                    if e.range_sigma_m.is_some() {
                        return Err(Error::Calib(format!(
                            "sensors.{name}.range_sigma_m: only a LiDAR has a range noise"
                        )));
                    }
                    if imu.is_some() {
                        return Err(Error::Calib(format!(
                            "sensors.{name}: a second IMU; mmslam uses exactly one IMU as the body frame"
                        )));
                    }
                    imu = Some(imu_from_entry(&name, &e, pose)?);
                }
                SensorKindEntry::Spinning | SensorKindEntry::SolidState => {
                    let kind = if e.kind == SensorKindEntry::Spinning {
                        LidarKind::Spinning
                    } else {
                        LidarKind::SolidState
                    };
                    let id = u8::try_from(lidars.len())
                        .map_err(|_| Error::Calib("more than 255 LiDARs".into()))?;
                    let range_sigma_m = e
                        .range_sigma_m
                        .unwrap_or_else(|| kind.default_range_sigma_m());
                    if !(range_sigma_m > 0.0 && range_sigma_m < 1.0) {
                        return Err(Error::Calib(format!(
                            "sensors.{name}.range_sigma_m = {range_sigma_m} is not a plausible range noise (0 < sigma < 1 m)"
                        )));
                    }
                    lidars.push(LidarCalib {
                        id: SensorId(id),
                        name,
                        topic: e.topic,
                        kind,
                        time_offset_s: e.time_offset_s,
                        body_from_lidar: pose,
                        range_sigma_m,
                    });
                }
            }
        }
        Ok(Rig { imu, lidars })
    }

    /// Human-readable TOML, the same layout the simulator and `mmslam calibrate` write.
    pub fn to_toml_string(&self) -> String {
        let mut s = String::from(
            "# mmslam rig: body = IMU frame; translation in metres; quaternion x, y, z, w;\n\
             # t_imu = t_sensor + time_offset_s\n",
        );
        if let Some(imu) = &self.imu {
            let _ = writeln!(s, "\n[sensors.{}]", imu.name);
            write_common(
                &mut s,
                &imu.topic,
                "imu",
                imu.time_offset_s,
                &imu.body_from_imu,
            );
            let unit = match imu.accel_unit {
                AccelUnit::G => "g",
                AccelUnit::MetersPerSecond2 => "m/s^2",
                AccelUnit::Auto => "auto",
            };
            let _ = writeln!(s, "accel_unit = \"{unit}\"");
            let _ = writeln!(s, "gravity_m_s2 = {:?}", imu.gravity_m_s2);
            let _ = writeln!(
                s,
                "gyro_noise_density = {:e}   # rad/s/sqrt(Hz)",
                imu.noise.gyro_noise_density
            );
            let _ = writeln!(
                s,
                "accel_noise_density = {:e}  # m/s^2/sqrt(Hz)",
                imu.noise.accel_noise_density
            );
            let _ = writeln!(
                s,
                "gyro_random_walk = {:e}     # rad/s^2/sqrt(Hz)",
                imu.noise.gyro_random_walk
            );
            let _ = writeln!(
                s,
                "accel_random_walk = {:e}    # m/s^3/sqrt(Hz)",
                imu.noise.accel_random_walk
            );
            let _ = writeln!(s, "rate_hz = {:?}", imu.rate_hz);
        }
        for l in &self.lidars {
            let _ = writeln!(s, "\n[sensors.{}]", l.name);
            let kind = match l.kind {
                LidarKind::Spinning => "spinning",
                LidarKind::SolidState => "solid_state",
            };
            write_common(&mut s, &l.topic, kind, l.time_offset_s, &l.body_from_lidar);
            let _ = writeln!(s, "range_sigma_m = {:?}", l.range_sigma_m);
        }
        s
    }

    pub fn lidar(&self, id: SensorId) -> Option<&LidarCalib> {
        self.lidars.get(id.0 as usize)
    }

    pub fn lidar_by_name(&self, name: &str) -> Option<&LidarCalib> {
        self.lidars.iter().find(|l| l.name == name)
    }
}

fn write_common(s: &mut String, topic: &str, kind: &str, offset: f64, pose: &Pose) {
    let t = translation(pose);
    let q = quat_xyzw(pose);
    let _ = writeln!(s, "topic = {topic:?}");
    let _ = writeln!(s, "kind = \"{kind}\"");
    let _ = writeln!(s, "time_offset_s = {offset:?}");
    let _ = writeln!(
        s,
        "body_from_sensor = {{ translation = [{:?}, {:?}, {:?}], rotation_xyzw = [{:?}, {:?}, {:?}, {:?}] }}",
        t[0], t[1], t[2], q[0], q[1], q[2], q[3]
    );
}

fn pose_entry_to_pose(name: &str, p: &PoseEntry) -> Result<Pose> {
    let qn = p.rotation_xyzw.iter().map(|v| v * v).sum::<f64>().sqrt();
    if !p
        .translation
        .iter()
        .chain(p.rotation_xyzw.iter())
        .all(|v| v.is_finite())
    {
        return Err(Error::Calib(format!(
            "sensors.{name}.body_from_sensor has a non-finite value"
        )));
    }
    if (qn - 1.0).abs() > 1e-3 {
        return Err(Error::Calib(format!(
            "sensors.{name}.body_from_sensor.rotation_xyzw has norm {qn:.6}, expected a unit quaternion [x, y, z, w]"
        )));
    }
    Ok(pose_from_xyz_quat_xyzw(p.translation, p.rotation_xyzw))
}

fn imu_from_entry(name: &str, e: &SensorEntry, pose: Pose) -> Result<ImuCalib> {
    let positive = |key: &str, v: Option<f64>, default: f64| -> Result<f64> {
        let v = v.unwrap_or(default);
        if v.is_finite() && v > 0.0 {
            Ok(v)
        } else {
            Err(Error::Calib(format!(
                "sensors.{name}.{key} = {v} must be a positive number"
            )))
        }
    };
    let d = DEFAULT_IMU_NOISE;
    Ok(ImuCalib {
        name: name.to_string(),
        topic: e.topic.clone(),
        time_offset_s: e.time_offset_s,
        body_from_imu: pose,
        accel_unit: e.accel_unit.unwrap_or(AccelUnit::Auto),
        gravity_m_s2: positive("gravity_m_s2", e.gravity_m_s2, STANDARD_GRAVITY_M_S2)?,
        noise: ImuNoise {
            gyro_noise_density: positive(
                "gyro_noise_density",
                e.gyro_noise_density,
                d.gyro_noise_density,
            )?,
            accel_noise_density: positive(
                "accel_noise_density",
                e.accel_noise_density,
                d.accel_noise_density,
            )?,
            gyro_random_walk: positive("gyro_random_walk", e.gyro_random_walk, d.gyro_random_walk)?,
            accel_random_walk: positive(
                "accel_random_walk",
                e.accel_random_walk,
                d.accel_random_walk,
            )?,
        },
        rate_hz: positive("rate_hz", e.rate_hz, 200.0)?,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    const EXAMPLE: &str = r#"
[sensors.imu]
topic = "/livox/imu"
kind = "imu"
body_from_sensor = { translation = [0.0, 0.0, 0.0], rotation_xyzw = [0.0, 0.0, 0.0, 1.0] }
accel_unit = "g"

[sensors.velodyne]
topic = "/velodyne_points"
kind = "spinning"
time_offset_s = 0.023
body_from_sensor = { translation = [0.05, 0.02, 0.07], rotation_xyzw = [0.0, 0.0, 0.0261769, 0.9996573] }

[sensors.livox]
topic = "/livox/lidar"
kind = "solid_state"
body_from_sensor = { translation = [0.05512, 0.02226, -0.0297], rotation_xyzw = [0.0, 0.0, 0.0, 1.0] }
"#;

    #[test]
    fn parse_write_parse_is_identity() {
        let rig = Rig::from_toml_str(EXAMPLE).expect("example parses");
        assert_eq!(rig.lidars.len(), 2);
        assert_eq!(rig.lidars[0].name, "livox");
        assert_eq!(rig.lidars[1].kind, LidarKind::Spinning);
        assert_eq!(rig.imu.as_ref().map(|i| i.accel_unit), Some(AccelUnit::G));
        let again = Rig::from_toml_str(&rig.to_toml_string()).expect("written rig parses");
        assert_eq!(rig, again);
    }

    /// The range noise defaults by kind, can be set per LiDAR, survives a write, and is
    /// checked.
    #[test]
    fn range_sigma_defaults_by_kind_and_is_validated() {
        let rig = Rig::from_toml_str(EXAMPLE).expect("example parses");
        assert_eq!(
            rig.lidars[0].range_sigma_m, 0.02,
            "livox: solid-state default"
        );
        assert_eq!(
            rig.lidars[1].range_sigma_m, 0.03,
            "velodyne: spinning default"
        );
        let set = EXAMPLE.replace(
            "time_offset_s = 0.023",
            "time_offset_s = 0.023\nrange_sigma_m = 0.015",
        );
        let rig = Rig::from_toml_str(&set).expect("range_sigma_m parses");
        assert_eq!(rig.lidars[1].range_sigma_m, 0.015);
        let again = Rig::from_toml_str(&rig.to_toml_string()).expect("written rig parses");
        assert_eq!(again.lidars[1].range_sigma_m, 0.015);
        for bad in ["0.0", "-0.01", "2.0", "nan"] {
            let text = EXAMPLE.replace(
                "time_offset_s = 0.023",
                &format!("time_offset_s = 0.023\nrange_sigma_m = {bad}"),
            );
            let err = Rig::from_toml_str(&text).expect_err(bad);
            assert!(
                err.to_string().contains("sensors.velodyne.range_sigma_m"),
                "{err}"
            );
        }
        let on_imu = EXAMPLE.replace(
            "accel_unit = \"g\"",
            "accel_unit = \"g\"\nrange_sigma_m = 0.01",
        );
        let err = Rig::from_toml_str(&on_imu).expect_err("IMU with a range noise");
        assert!(
            err.to_string().contains("sensors.imu.range_sigma_m"),
            "{err}"
        );
    }

    #[test]
    fn rejects_unknown_keys_and_bad_quaternions() {
        let typo = EXAMPLE.replace("time_offset_s = 0.023", "time_ofset_s = 0.023");
        assert!(Rig::from_toml_str(&typo).is_err());
        let bad = EXAMPLE.replace("0.0261769, 0.9996573", "0.5, 0.5");
        let err = Rig::from_toml_str(&bad).expect_err("non-unit quaternion");
        assert!(err.to_string().contains("sensors.velodyne"), "{err}");
    }
}
