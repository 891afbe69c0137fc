# dualgrid run on a synthetic stereo street in KITTI layout, e.g. the demo's
#   dualgrid synth --scene street --trajectory walk --frames 200 --resolution-scale 0.5 --format kitti --out DIR
#   dualgrid run --config configs/synthetic_street.yaml --data DIR --out OUT --eval
# Tuned for half KITTI resolution (620x188): SGBM at that resolution (downscale 1) and depth up
# to 15 m (beyond, a disparity step of SGBM's 1/16 px sub-pixel noise is metres). For a
# full-resolution street use configs/kitti_stereo.yaml.
pose_source: vo
integrator: rfusion
voxel_size_m: 0.2
truncation_m: 0          # 0 = max(4 voxels, 6 x the first frame's depth noise)
min_depth_m: 2
max_depth_m: 15
use_color: true
dense_stereo:
  downscale: 1
  max_disparity_px: 64
ba:
  enabled: true
  local_window_keyframes: 10
refresh:
  enabled: true
checkpoint:
  every_frames: 500       # a checkpoint every 500 frames; continue a killed run with --resume
