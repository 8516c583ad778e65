# KISS-ICP 1.3.0 "room" config of ../shared/docs/peers.md: max_range 30 m, min_range 0.5 m,
# voxel 0.3 m, 2 threads. The output folder comes from the environment (kiss_icp_out_dir=...).
data:
  deskew: true
  max_range: 30.0
  min_range: 0.5
mapping:
  voxel_size: 0.3
registration:
  max_num_threads: 2
