# KISS-ICP 1.3.0 defaults (kiss_icp_dump_config) except the thread count: deskew on,
# max_range 100 m, min_range 0, voxel = max_range / 100 = 1.0 m, adaptive threshold.
# The output folder comes from the environment (kiss_icp_out_dir=...), see scripts/bench.py.
data:
  deskew: true
  max_range: 100.0
  min_range: 0.0
registration:
  max_num_threads: 2
