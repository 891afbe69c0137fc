# dualgrid run on a synthetic stereo street (dualgrid synth --scene street ...), KITTI layout.
#   dualgrid run --config configs/synthetic_street.yaml --data DIR --out OUT --eval
pose_source: vo
integrator: rfusion
voxel_size_m: 0.2
truncation_m: 0
min_depth_m: 2
max_depth_m: 30
use_color: true
dense_stereo:
  downscale: 2
  max_disparity_px: 128
ba:
  enabled: true
  local_window_keyframes: 10
refresh:
  enabled: true
  min_translation_m: 0.2
