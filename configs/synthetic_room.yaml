# dualgrid run on a synthetic room (dualgrid synth --scene room ...) with its exact poses.
#   dualgrid run --config configs/synthetic_room.yaml --data DIR --out OUT --eval
pose_source: supplied
integrator: rfusion
voxel_size_m: 0.02
truncation_m: 0
max_depth_m: 6
use_color: true
