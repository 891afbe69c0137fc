depth_dir: depth
intrinsics:
  fx: 525
  fy: 525
  cx: 319.5
  cy: 239.5
  width: 640
  height: 480
poses: poses
pose_format: matrix4x4_per_file
pose_convention: world_to_camera
depth_encoding: disparity
depth_scale: 0.0625
baseline_m: 0.12
invalid_values: [0, 65535]
timestamps: times.txt
frame_period_s: 0.05
