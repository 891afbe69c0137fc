# dualgrid run on a 7-Scenes sequence with its supplied poses (no tracking, no BA).
#   dualgrid run --config configs/sevenscenes_posed.yaml --data DIR --out OUT
pose_source: supplied
integrator: rfusion
voxel_size_m: 0.02
truncation_m: 0
max_depth_m: 4
use_color: true
