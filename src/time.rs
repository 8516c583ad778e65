//! Time stamps: signed 64-bit nanoseconds, so sums and differences are exact.

use std::fmt;

/// A point in time in nanoseconds. Inside the pipeline it is always in the reference (IMU) clock.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct Stamp(pub i64);

impl Stamp {
    /// From whole seconds and nanoseconds, as in a ROS `time`.
    pub fn from_sec_nsec(sec: i64, nsec: i64) -> Self {
        Stamp(sec.saturating_mul(1_000_000_000).saturating_add(nsec))
    }

    /// From floating-point seconds, rounded to the nearest nanosecond.
    pub fn from_secs_f64(secs: f64) -> Self {
        Stamp((secs * 1e9).round() as i64)
    }

    /// Seconds as f64 (loses sub-nanosecond precision only beyond ~104 days of epoch time).
    pub fn as_secs_f64(self) -> f64 {
        // Split to keep full precision for epoch-scale stamps.
        let s = self.0.div_euclid(1_000_000_000);
        let ns = self.0.rem_euclid(1_000_000_000);
        s as f64 + ns as f64 * 1e-9
    }

    pub fn nanos(self) -> i64 {
        self.0
    }

    /// `self - earlier` in seconds.
    pub fn secs_since(self, earlier: Stamp) -> f64 {
        // In i128: two stamps from a corrupt file can be i64::MAX apart and more (the
        // ros2_sqlite fuzz target found an overflow here).
        (i128::from(self.0) - i128::from(earlier.0)) as f64 * 1e-9
    }

    /// Shift by a duration in seconds.
    pub fn offset_secs(self, secs: f64) -> Stamp {
        Stamp(self.0.saturating_add((secs * 1e9).round() as i64))
    }
}

impl fmt::Display for Stamp {
    /// Seconds with nanosecond precision, e.g. `1700000000.123456789`.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let s = self.0.div_euclid(1_000_000_000);
        let ns = self.0.rem_euclid(1_000_000_000);
        write!(f, "{s}.{ns:09}")
    }
}

/// Serialized as floating-point seconds (JSON reports).
impl serde::Serialize for Stamp {
    fn serialize<S: serde::Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        s.serialize_f64(self.as_secs_f64())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn secs_since_does_not_overflow_on_extreme_stamps() {
        let d = Stamp(i64::MAX).secs_since(Stamp(i64::MIN));
        assert!((d - 18_446_744_073.709_553).abs() < 1e-3, "{d}");
        assert!((Stamp(5).secs_since(Stamp(2)) - 3e-9).abs() < 1e-20);
    }

    #[test]
    fn display_and_roundtrip() {
        let t = Stamp::from_sec_nsec(1_700_000_000, 5);
        assert_eq!(t.to_string(), "1700000000.000000005");
        assert_eq!(Stamp(-1).to_string(), "-1.999999999");
        assert_eq!(Stamp::from_secs_f64(1.25).0, 1_250_000_000);
        assert!((Stamp(2_500_000_000).secs_since(Stamp(1_000_000_000)) - 1.5).abs() < 1e-12);
    }
}
