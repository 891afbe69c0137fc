# dualgrid run on a posed-depth manifest (IPS-like sensors: depth images + poses, docs/datasets.md).
#   dualgrid run --config configs/posed_depth.yaml --data MANIFEST.yaml --out OUT
pose_source: supplied
integrator: rfusion
voxel_size_m: 0.05
truncation_m: 0
max_depth_m: 10
use_color: true
