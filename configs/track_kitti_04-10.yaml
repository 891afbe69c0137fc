# dualgrid track on KITTI odometry sequences 04-10 (calibration of 2011-09-30: fx 707.0912,
# B 0.5372 m). Every key: dualgrid track --print-config; docs/tracking.md "Far-field stereo".
#   dualgrid track --config configs/track_kitti_04-10.yaml --data DIR --out OUT
# The rectified pairs of this calibration measure every disparity 0.2 px too small (measured
# against the ground-truth poses of sequence 06, frames 0-50: `dualgrid track` prints the
# residual offset when the dataset has poses.txt). dualgrid run: the same keys under tracker.
stereo:
  disparity_offset_px: -0.20
keyframe:
  min_tracked_close: 70
