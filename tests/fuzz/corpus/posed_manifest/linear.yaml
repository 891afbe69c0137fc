depth_dir: depth
color_dir: color
intrinsics: {fx: 30, fy: 30, cx: 15.5, cy: 11.5, width: 32, height: 24}
poses: poses.txt
pose_format: tum
depth_encoding: linear
depth_scale: 0.001
