#!/usr/bin/env python3
"""RKO-LIO 0.4.0 (PyPI `rko-lio`) on a ROS 1 bag whose IMU reports acceleration in g.

This is `rko_lio -c CONFIG --imu TOPIC --lidar TOPIC -n NAME -o LOG_DIR BAG_DIR` (the CLI's own
sequence: rosbag loader -> LidarIMUSequencer -> LIOPipeline -> dump_results_to_disk) with one
difference: each IMU acceleration is multiplied by --accel-scale before it reaches the
estimator. RKO-LIO takes acceleration in m/s^2 as it is (`LIOPipeline.add_imu`); the Livox
Horizon's built-in IMU, and therefore the simulator's `/livox/imu`, publishes it in g
(rig.toml `accel_unit = "g"`), so the benchmark passes --accel-scale 9.80665. Nothing else in
the data or the estimator is touched.

  .venv-peers/bin/python scripts/peers/rko_lio_run.py --config rko.yaml --imu /livox/imu \
      --lidar /velodyne_points --accel-scale 9.80665 --log-dir OUT --run-name office BAG_DIR
Output: OUT/<run-name>_0/<run-name>_0_tum.txt (world_from_base at each scan end; base is the
frame the config's extrinsics map into) and config.yaml, as the CLI writes them.
"""
import argparse
import sys
from pathlib import Path

import yaml
from tqdm import tqdm

from rko_lio.config import PipelineConfig
from rko_lio.dataloaders.rosbag import RosbagDataLoader
from rko_lio.dataloaders.sequencer import LidarIMUSequencer
from rko_lio.lio_pipeline import LIOPipeline


class ScaledImuLoader(RosbagDataLoader):
    """The CLI's rosbag loader with the IMU acceleration converted to m/s^2."""

    accel_scale = 1.0

    def read_imu(self, data):
        sample = super().read_imu(data)
        sample["acceleration"] = [a * self.accel_scale for a in sample["acceleration"]]
        return sample


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("bag_dir", type=Path, help="folder holding the ROS 1 .bag (RKO-LIO reads folders)")
    ap.add_argument("--config", type=Path, required=True)
    ap.add_argument("--imu", required=True)
    ap.add_argument("--lidar", required=True)
    ap.add_argument("--accel-scale", type=float, default=1.0, help="m/s^2 per unit of the IMU's acceleration")
    ap.add_argument("--log-dir", type=Path, required=True)
    ap.add_argument("--run-name", required=True)
    a = ap.parse_args()

    user = yaml.safe_load(a.config.read_text()) or {}
    user["log_dir"] = str(a.log_dir)
    user["run_name"] = a.run_name
    user["viz"] = False
    cfg = PipelineConfig.from_dict(user)
    if cfg.extrinsic_imu2base_quat_xyzw_xyz is None or cfg.extrinsic_lidar2base_quat_xyzw_xyz is None:
        print("rko_lio_run: the config must give both extrinsics", file=sys.stderr)
        return 2

    ScaledImuLoader.accel_scale = a.accel_scale
    loader = ScaledImuLoader(a.bag_dir, a.imu, a.lidar, None, None, None, cfg.lidar_timestamps)
    data = LidarIMUSequencer(loader)
    print("Loaded dataloader:", data, f"(IMU acceleration x {a.accel_scale})")
    pipeline = LIOPipeline(cfg)
    for kind, d in tqdm(data, total=len(data), desc="data", mininterval=5.0):
        if kind == "imu":
            pipeline.add_imu(**d)
        else:
            pipeline.register_scan(**d)
    pipeline.dump_results_to_disk()
    return 0


if __name__ == "__main__":
    sys.exit(main())
