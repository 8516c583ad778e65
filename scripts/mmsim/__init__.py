"""mmsim: deterministic multi-LiDAR + IMU simulator for mmslam (VLP-16, Livox Horizon, Horizon IMU)."""

__version__ = "0.1.0"
