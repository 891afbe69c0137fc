#!/usr/bin/python3
"""Step lengths of an estimated trajectory against the ground truth (docs/tracking.md
"Far-field stereo"): per pair of consecutive frames |t_est| / |t_gt|, its median, the ratio of
the path lengths (sums of the steps: frame-to-frame noise lengthens it) and of the end
distances (the last pose's distance from the first). Both files in KITTI format (12 numbers a line, or a timestamp and 12), paired by
line. usage: step_ratio.py GT EST [--all]"""
import sys

import numpy as np


def load(path):
    poses = []
    for line in open(path):
        v = [float(x) for x in line.split()]
        if len(v) == 13:
            v = v[1:]
        if len(v) != 12:
            continue
        T = np.eye(4)
        T[:3, :4] = np.array(v).reshape(3, 4)
        poses.append(T)
    return poses


def main():
    if len(sys.argv) < 3:
        sys.exit(__doc__)
    gt, est = load(sys.argv[1]), load(sys.argv[2])
    n = min(len(gt), len(est))
    if n < 2:
        sys.exit("step_ratio.py: fewer than two pairs of poses")
    dg = np.array([np.linalg.norm(gt[i][:3, 3] - gt[i - 1][:3, 3]) for i in range(1, n)])
    de = np.array([np.linalg.norm(est[i][:3, 3] - est[i - 1][:3, 3]) for i in range(1, n)])
    r = de / dg
    end = np.linalg.norm(est[n - 1][:3, 3] - est[0][:3, 3]) / np.linalg.norm(
        gt[n - 1][:3, 3] - gt[0][:3, 3])
    print(f"pairs {n}  path {dg.sum():.2f} m  step ratio median {np.median(r):.4f} "
          f"(min {r.min():.3f}, max {r.max():.3f})  path length ratio {de.sum() / dg.sum():.4f}  "
          f"end distance ratio {end:.4f}")
    if "--all" in sys.argv:
        print(" ".join(f"{x:.3f}" for x in r))


if __name__ == "__main__":
    main()
