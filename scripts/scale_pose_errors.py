#!/usr/bin/python3
"""Writes trajectories whose pose errors are a run's own errors scaled by s (docs/benchmarks.md
"What pose accuracy the map needs").

How much of a final map's surface error is the pose error, and what ATE would reach a target: the
estimated trajectory is aligned to the ground truth (SE(3) on the positions, as `dualgrid eval
traj` does), each pose's residual error d_i = G_i^-1 A E_i is scaled in the tangent space,
P_i(s) = G_i Exp(s Log(d_i)), so s = 0 is the ground truth, s = 1 the aligned run and s in between
the run's error shape (drift, bends, jitter) at a fraction of its size. Fusing each P(s) with
`pose_source: supplied` gives the surface error against the ATE of that error shape.

  /usr/bin/python3 scripts/scale_pose_errors.py --gt poses.txt --est OUT/trajectory.kitti.txt \
      --scales 0.1,0.25,0.5,1 --out-dir DIR      # writes DIR/poses_s<s>.txt, prints each ATE

KITTI pose files (12 numbers per line, T_w_c row-major); both files need the same frame count.
"""
import argparse
import os
import sys

import numpy as np


def load_kitti(path):
    try:
        m = np.loadtxt(path, ndmin=2)
    except (OSError, ValueError) as e:
        sys.exit(f"error: {path}: {e}")
    if m.shape[1] != 12:
        sys.exit(f"error: {path}: expected 12 numbers per line, got {m.shape[1]}")
    t = np.tile(np.eye(4), (len(m), 1, 1))
    t[:, :3, :] = m.reshape(-1, 3, 4)
    return t


def so3_log(r):
    cos = np.clip((np.trace(r) - 1.0) / 2.0, -1.0, 1.0)
    theta = np.arccos(cos)
    w = 0.5 * np.array([r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1]])
    return w if theta < 1e-9 else theta / np.sin(theta) * w


def so3_exp(w):
    theta = np.linalg.norm(w)
    k = np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])
    if theta < 1e-12:
        return np.eye(3) + k
    return np.eye(3) + np.sin(theta) / theta * k + (1.0 - np.cos(theta)) / theta**2 * k @ k


def align_se3(gt_positions, est_positions):
    """The rigid A minimising sum |p_gt - A p_est|^2 (Umeyama without scale)."""
    mg, me = gt_positions.mean(0), est_positions.mean(0)
    u, _, vt = np.linalg.svd((gt_positions - mg).T @ (est_positions - me))
    d = np.diag([1.0, 1.0, np.sign(np.linalg.det(u @ vt))])
    a = np.eye(4)
    a[:3, :3] = u @ d @ vt
    a[:3, 3] = mg - a[:3, :3] @ me
    return a


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--gt", required=True, help="ground-truth KITTI poses")
    p.add_argument("--est", required=True, help="estimated KITTI poses (same frames)")
    p.add_argument("--scales", default="0.1,0.25,0.5,1", help="comma list of s >= 0")
    p.add_argument("--out-dir", required=True)
    a = p.parse_args()
    gt, est = load_kitti(a.gt), load_kitti(a.est)
    if len(gt) != len(est):
        sys.exit(f"error: {a.est}: {len(est)} poses, {a.gt} has {len(gt)}")
    try:
        scales = [float(s) for s in a.scales.split(",")]
    except ValueError:
        sys.exit(f"error: --scales: not a comma list of numbers: {a.scales}")
    if any(not s >= 0.0 for s in scales):
        sys.exit("error: --scales: every s must be >= 0")
    os.makedirs(a.out_dir, exist_ok=True)
    align = align_se3(gt[:, :3, 3], est[:, :3, 3])
    residuals = [np.linalg.inv(g) @ align @ e for g, e in zip(gt, est)]
    for s in scales:
        poses = []
        for g, d in zip(gt, residuals):
            scaled = np.eye(4)
            scaled[:3, :3] = so3_exp(s * so3_log(d[:3, :3]))
            scaled[:3, 3] = s * d[:3, 3]
            poses.append(g @ scaled)
        poses = np.array(poses)
        ate = np.sqrt(np.mean(np.sum((poses[:, :3, 3] - gt[:, :3, 3]) ** 2, axis=1)))
        path = os.path.join(a.out_dir, f"poses_s{s:g}.txt")
        tmp = path + ".tmp"
        np.savetxt(tmp, poses[:, :3, :].reshape(-1, 12), fmt="%.9g")
        os.replace(tmp, path)  # atomic: a reader never sees half a file
        print(f"s={s:g}: ATE {ate:.4f} m -> {path}")


if __name__ == "__main__":
    main()
