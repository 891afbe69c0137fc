depth_dir: d
intrinsics: {fx: 100, fy: 100, cx: 50, cy: 40, width: 100, height: 80}
poses: p.txt
pose_format: kitti
depth_encoding: float32
