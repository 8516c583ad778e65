"""Command line: python -m mmsim --scenario NAME --out DIR [options]."""

from __future__ import annotations

import argparse
import sys

from .scenes import SCENARIOS


def parser():
    p = argparse.ArgumentParser(prog="mmsim", description=__doc__)
    p.add_argument("--scenario", required=True, choices=sorted(SCENARIOS))
    p.add_argument("--out", required=True, help="output root; files go to OUT/<name>/")
    p.add_argument("--name", default=None, help="output sub-folder and file stem (default: scenario)")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--duration-scale", type=float, default=1.0,
                   help="simulate static start + F x the motion (F < 1 truncates; no return to start)")
    p.add_argument("--speed-scale", type=float, default=1.0,
                   help="street only: drive the loop F x faster (3.6 m/s x F); shorter bag, same path")
    p.add_argument("--points-scale", type=float, default=1.0,
                   help="scales VLP-16 azimuth steps (1800) and Livox point rate (240k/s)")
    p.add_argument("--velodyne-points-scale", type=float, default=None)
    p.add_argument("--livox-points-scale", type=float, default=None)
    p.add_argument("--velodyne-clock-offset-s", type=float, default=0.0,
                   help="velodyne stamps = true time - X; rig time_offset_s = X")
    p.add_argument("--livox-clock-offset-s", type=float, default=0.0,
                   help="livox LiDAR stamps = true time - Y (IMU unchanged); rig time_offset_s = Y")
    p.add_argument("--formats", default="ros1,ros2,mcap",
                   help="comma list of ros1, ros2, mcap, db3 (ROS 2 sqlite3), ros1mcap (ROS1-encoded MCAP)")
    p.add_argument("--livox-pointcloud2", action="store_true", help="also write /livox/points (PointCloud2)")
    p.add_argument("--static-s", type=float, default=None, help="override the static start duration")
    p.add_argument("--end-still-s", type=float, default=1.0, help="still time at the end (at the start pose)")
    p.add_argument("--ros1-compression", default="none", choices=["none", "bz2", "lz4"])
    p.add_argument("--ros2-compress", action="store_true", help="zstd chunks in the ROS 2 bag's MCAP")
    p.add_argument("--threads", type=int, default=2, help="ray-casting threads")
    p.add_argument("--quiet", action="store_true")
    p.add_argument("--head-s", type=float, default=None,
                   help="formats listed in --head-formats get only messages logged in the first S seconds")
    p.add_argument("--head-formats", default="", help="comma list (see --head-s)")
    return p


def main(argv=None):
    a = parser().parse_args(argv)
    from .sim import Config, run

    cfg = Config(scenario=a.scenario, out=a.out, name=a.name, seed=a.seed,
                 duration_scale=a.duration_scale, speed_scale=a.speed_scale,
                 points_scale=a.points_scale,
                 velodyne_points_scale=a.velodyne_points_scale, livox_points_scale=a.livox_points_scale,
                 velodyne_clock_offset_s=a.velodyne_clock_offset_s,
                 livox_clock_offset_s=a.livox_clock_offset_s,
                 formats=tuple(f.strip() for f in a.formats.split(",") if f.strip()),
                 livox_pointcloud2=a.livox_pointcloud2, static_s=a.static_s, end_still_s=a.end_still_s,
                 ros1_compression=a.ros1_compression, ros2_compress=a.ros2_compress,
                 threads=a.threads, quiet=a.quiet, head_s=a.head_s,
                 head_formats=tuple(f for f in a.head_formats.split(",") if f))
    run(cfg)
    return 0


if __name__ == "__main__":
    sys.exit(main())
