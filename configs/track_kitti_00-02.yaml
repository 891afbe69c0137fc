# dualgrid track on KITTI odometry sequences 00-02 (calibration of 2011-10-03: fx 718.856,
# B 0.5372 m). Every key: dualgrid track --print-config; docs/tracking.md "Far-field stereo".
#   dualgrid track --config configs/track_kitti_00-02.yaml --data DIR --out OUT
# The rectified pairs of this calibration measure every disparity 0.85 px too small (measured
# against the ground-truth poses of sequence 01, frames 0-25: `dualgrid track` prints the
# residual offset when the dataset has poses.txt). dualgrid run: the same keys under tracker.
stereo:
  disparity_offset_px: -0.85
keyframe:
  min_tracked_close: 70     # a keyframe when the close points run out (highways: most points far)
