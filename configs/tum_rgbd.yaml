# dualgrid run on a TUM RGB-D / ICL-NUIM sequence with RGB-D visual odometry.
#   dualgrid run --config configs/tum_rgbd.yaml --data DIR --out OUT [--camera-preset tum1]
pose_source: vo
integrator: rfusion
voxel_size_m: 0.02
truncation_m: 0
max_depth_m: 4
use_color: true
ba:
  enabled: true
refresh:
  enabled: true
