# dualgrid run on KITTI odometry stereo (image_0 / image_1, calib.txt, optional poses.txt).
#   dualgrid run --config configs/kitti_stereo.yaml --data DIR --out OUT [--eval]
# Stereo VO -> dense SGBM depth at half resolution -> RFusion into the primary grid; local BA per
# keyframe, a global BA at the end, refresh (re-fusion of the keyframes with corrected poses).
# Every key: dualgrid run --print-config; docs/configuration.md.
# The rectified KITTI pairs measure every disparity too small by a constant of their calibration
# (docs/tracking.md "Far-field stereo"), which lengthens every step on far scenes (KITTI 01: ATE
# 0.90 -> 0.08 m with it): for sequences 00-02 add
#   --set tracker.stereo.disparity_offset_px=-0.85 --set tracker.keyframe.min_tracked_close=70
# and for 04-10 the same with -0.20 (configs/track_kitti_00-02.yaml, track_kitti_04-10.yaml).
pose_source: vo
integrator: rfusion
voxel_size_m: 0.2
truncation_m: 0          # 0 = max(4 voxels, 6 x the first frame's depth noise)
min_depth_m: 2
max_depth_m: 30
use_color: true          # KITTI grey images become grey vertex colours
dense_stereo:
  downscale: 2
  max_disparity_px: 128
ba:
  enabled: true
  local_window_keyframes: 10
refresh:
  enabled: true
checkpoint:
  every_frames: 500       # a checkpoint every 500 frames; continue a killed run with --resume
