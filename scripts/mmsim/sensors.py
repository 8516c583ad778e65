"""Sensor models: Velodyne VLP-16, Livox Horizon (+ built-in IMU).

All times here are float64 seconds of the *true* (reference = IMU) clock,
relative to the start of the sequence.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .trajectory import DEG, G

# VLP-16: laser firing order (laser id 0..15) -> elevation; ring = (elev + 15) / 2
VLP_ELEV_DEG = np.array([-15, 1, -13, 3, -11, 5, -9, 7, -7, 9, -5, 11, -3, 13, -1, 15], float)
VLP_RING = ((VLP_ELEV_DEG + 15) / 2).astype(np.uint16)
VLP_FIRING_DT = 2.304e-6  # s between consecutive lasers of one firing sequence


@dataclass
class VelodyneModel:
    rate_hz: float = 10.0
    n_azimuth: int = 1800  # columns (firing sequences) per revolution
    columns_per_packet: int = 24
    min_range: float = 0.5
    max_range: float = 100.0
    range_sigma: float = 0.03
    dropout_prob: float = 0.003  # random missing returns
    grazing_cos_min: float = 0.035  # returns with |cos(incidence)| below this are lost
    intensity_sigma: float = 2.0
    azimuth0: float = 0.0  # azimuth at t = 0 (rad); rotates clockwise seen from above
    frame_id: str = "velodyne"

    @property
    def period(self):
        return 1.0 / self.rate_hz

    def sweep_rays(self, t_start):
        """Rays of one revolution starting at t_start: times (N,), dirs (N,3) in the
        sensor frame, rings (N,), column index, in driver (packet) order."""
        n = self.n_azimuth
        dt_col = self.period / n
        col = np.repeat(np.arange(n), 16)
        laser = np.tile(np.arange(16), n)
        t = t_start + col * dt_col + laser * VLP_FIRING_DT
        az = self.azimuth0 - 2 * math.pi * self.rate_hz * t  # clockwise
        el = VLP_ELEV_DEG[laser] * DEG
        ce = np.cos(el)
        d = np.stack([ce * np.cos(az), ce * np.sin(az), np.sin(el)], 1)
        return t, d, VLP_RING[laser], col

    def packet_stamps(self, t_start):
        n = self.n_azimuth
        dt_col = self.period / n
        first_cols = np.arange(0, n, self.columns_per_packet)
        return t_start + first_cols * dt_col


@dataclass
class LivoxModel:
    rate_hz: float = 10.0
    points_per_second: float = 240000.0
    points_per_packet: int = 96
    n_lines: int = 6
    fov_h_deg: float = 81.7
    fov_v_deg: float = 25.1
    min_range: float = 0.5
    max_range: float = 150.0
    range_sigma: float = 0.02
    dropout_prob: float = 0.002
    grazing_cos_min: float = 0.035
    reflectivity_sigma: float = 2.0
    f_h: float = 24.37  # Hz: horizontal sweep of each line
    f_v: float = 211.3  # Hz: vertical zig-zag within each line's band
    f_drift: float = 1.713  # Hz: slow drift making the pattern non-repetitive
    frame_id: str = "livox_frame"
    lidar_id: int = 0

    @property
    def period(self):
        return 1.0 / self.rate_hz

    @property
    def point_interval_ns(self):
        return int(round(1e9 / self.points_per_second))

    @property
    def packet_interval_ns(self):
        return int(round(1e9 * self.points_per_packet / self.points_per_second))

    @property
    def points_per_msg(self):
        return int(round(self.points_per_second * self.period))

    def offsets_ns(self):
        """offset_time of each point of a message as the driver computes it:
        packet_offset + index_in_packet * point_interval."""
        i = np.arange(self.points_per_msg, dtype=np.int64)
        return (i // self.points_per_packet) * self.packet_interval_ns + (
            i % self.points_per_packet) * self.point_interval_ns

    def directions(self, t_abs):
        """Unit directions in the Livox frame for points fired at absolute times
        t_abs (s); point k of the stream uses line k % 6 (given by the caller)."""
        raise NotImplementedError

    def pattern(self, t, line):
        """Non-repetitive 6-line pattern: each line sweeps horizontally (sinusoid,
        f_h), zig-zags vertically within its band (f_v), and its band centre drifts
        slowly (f_drift) with line-specific phases, so coverage keeps growing."""
        half_h = 0.5 * self.fov_h_deg * DEG
        half_v = 0.5 * self.fov_v_deg * DEG
        band = 2 * half_v / self.n_lines
        ph = line * (2 * math.pi / self.n_lines)
        a = half_h * np.sin(2 * math.pi * self.f_h * t + ph * 1.7)
        centre = -half_v + band * (line + 0.5)
        e = centre + 0.5 * band * (0.72 * np.sin(2 * math.pi * self.f_v * t + ph)
                                   + 0.28 * np.sin(2 * math.pi * self.f_drift * t + 2.3 * ph))
        ce = np.cos(e)
        return np.stack([ce * np.cos(a), ce * np.sin(a), np.sin(e)], 1)


@dataclass
class ImuModel:
    rate_hz: float = 200.0
    gyro_noise_density: float = 2.4e-4  # rad/s/sqrt(Hz)   (BMI088: 0.014 deg/s/sqrt(Hz))
    accel_noise_density: float = 1.7e-3  # m/s^2/sqrt(Hz)  (BMI088: ~175 ug/sqrt(Hz))
    gyro_random_walk: float = 2.0e-5  # rad/s^2/sqrt(Hz)
    accel_random_walk: float = 3.0e-4  # m/s^3/sqrt(Hz)
    gyro_bias_sigma: float = 0.3 * DEG  # rad/s, per-axis turn-on bias (1 sigma)
    accel_bias_sigma: float = 0.02 * G  # m/s^2, per-axis turn-on bias (1 sigma, 20 mg)
    frame_id: str = "livox_frame"
    gravity: float = G

    def simulate(self, t, gyro_true, acc_true, rng):
        """Returns measured gyro (rad/s), accel (m/s^2) and the true biases."""
        n = len(t)
        dt = 1.0 / self.rate_hz
        bg0 = rng.normal(0, self.gyro_bias_sigma, 3)
        ba0 = rng.normal(0, self.accel_bias_sigma, 3)
        bg = bg0 + np.cumsum(rng.normal(0, self.gyro_random_walk * math.sqrt(dt), (n, 3)), 0)
        ba = ba0 + np.cumsum(rng.normal(0, self.accel_random_walk * math.sqrt(dt), (n, 3)), 0)
        wg = rng.normal(0, self.gyro_noise_density * math.sqrt(self.rate_hz), (n, 3))
        wa = rng.normal(0, self.accel_noise_density * math.sqrt(self.rate_hz), (n, 3))
        return gyro_true + bg + wg, acc_true + ba + wa, bg, ba


@dataclass
class Rig:
    """body = IMU frame. body_from_sensor rotations (3x3) and translations (m)."""
    R_bv: np.ndarray = field(default_factory=lambda: np.eye(3))
    t_bv: np.ndarray = field(default_factory=lambda: np.zeros(3))
    R_bl: np.ndarray = field(default_factory=lambda: np.eye(3))
    t_bl: np.ndarray = field(default_factory=lambda: np.array([0.05512, 0.02226, -0.0297]))
    velodyne_offset_s: float = 0.0  # t_imu = t_velodyne_stamp + offset
    livox_offset_s: float = 0.0
