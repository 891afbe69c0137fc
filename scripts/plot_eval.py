#!/usr/bin/python3
"""PNG plots for `dualgrid eval` (called by the CLI; runs with Debian's python3-matplotlib).

  plot_eval.py surface DIR   surface_histogram.csv, surface_cdf.csv -> surface_histogram.png, surface_cdf.png
  plot_eval.py traj DIR      traj_pairs.csv -> traj_top.png, traj_error.png
"""
import os
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def save(fig, path):
    tmp = path + ".tmp.png"
    fig.savefig(tmp, dpi=110, bbox_inches="tight")
    plt.close(fig)
    os.replace(tmp, path)  # atomic, like every dualgrid output


def surface(d):
    h = np.genfromtxt(os.path.join(d, "surface_histogram.csv"), delimiter=",", names=True)
    lo_mm = h["bin_lo_m"] * 1e3
    width = lo_mm[1] - lo_mm[0] if len(lo_mm) > 1 else 1.0
    fig, ax = plt.subplots(figsize=(7, 4))
    for name, colour in (("accuracy", "tab:blue"), ("completeness", "tab:orange")):
        counts = h[name + "_count"]
        total = max(counts.sum(), 1)
        ax.bar(lo_mm, counts / total, width=width, align="edge", alpha=0.55, label=name, color=colour)
    ax.set_xlabel("distance [mm] (last bin: beyond)")
    ax.set_ylabel("share of points")
    ax.set_title("Surface error histogram")
    ax.legend()
    save(fig, os.path.join(d, "surface_histogram.png"))

    c = np.genfromtxt(os.path.join(d, "surface_cdf.csv"), delimiter=",", names=True)
    fig, ax = plt.subplots(figsize=(7, 4))
    ax.plot(c["distance_m"] * 1e3, c["accuracy_cdf"], label="accuracy")
    ax.plot(c["distance_m"] * 1e3, c["completeness_cdf"], label="completeness")
    ax.set_xlabel("distance [mm]")
    ax.set_ylabel("cumulative share")
    ax.set_ylim(0, 1.01)
    ax.grid(alpha=0.3)
    ax.set_title("Cumulative distribution of surface error")
    ax.legend()
    save(fig, os.path.join(d, "surface_cdf.png"))


def traj(d):
    p = np.genfromtxt(os.path.join(d, "traj_pairs.csv"), delimiter=",", names=True)
    gt = np.stack([p["gt_x"], p["gt_y"], p["gt_z"]], axis=1)
    est = np.stack([p["est_x"], p["est_y"], p["est_z"]], axis=1)
    # Top view: the two axes along which the ground truth spreads most.
    axes = np.argsort(-np.ptp(gt, axis=0))[:2]
    names = "xyz"
    fig, ax = plt.subplots(figsize=(6, 6))
    ax.plot(gt[:, axes[0]], gt[:, axes[1]], label="ground truth", color="black")
    ax.plot(est[:, axes[0]], est[:, axes[1]], label="estimate (aligned)", color="tab:red")
    ax.plot(gt[0, axes[0]], gt[0, axes[1]], "go", label="start")
    ax.set_xlabel(names[axes[0]] + " [m]")
    ax.set_ylabel(names[axes[1]] + " [m]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(alpha=0.3)
    ax.legend()
    ax.set_title("Trajectory, top view")
    save(fig, os.path.join(d, "traj_top.png"))

    fig, ax = plt.subplots(figsize=(7, 4))
    ax.plot(p["distance_m"], p["ate_m"])
    ax.set_xlabel("distance travelled [m]")
    ax.set_ylabel("position error after alignment [m]")
    ax.grid(alpha=0.3)
    ax.set_title("Trajectory error over distance")
    save(fig, os.path.join(d, "traj_error.png"))


def read_tum(path):
    rows = [l.split() for l in open(path) if l.strip() and not l.startswith("#")]
    return np.array([[float(v) for v in r[1:4]] for r in rows]).reshape(-1, 3)


def rigid_fit(a, b):
    """R, t with b ~ R a + t in the least-squares sense (Kabsch)."""
    ca, cb = a.mean(axis=0), b.mean(axis=0)
    u, _, vt = np.linalg.svd((a - ca).T @ (b - cb))
    sign = np.sign(np.linalg.det(vt.T @ u.T))
    r = vt.T @ np.diag([1.0, 1.0, sign]) @ u.T
    return r, cb - r @ ca


def apply_rigid(rt, points):
    r, t = rt
    return points @ r.T + t


def run(d):
    """dualgrid run: the corrected and the odometry trajectory (or, when --eval wrote
    eval_traj/traj_pairs.csv, the ground truth and the aligned estimate), top view ->
    trajectory.png."""
    est = read_tum(os.path.join(d, "trajectory.tum.txt"))
    vo_path = os.path.join(d, "trajectory_vo.tum.txt")
    vo = read_tum(vo_path) if os.path.exists(vo_path) else None
    pairs = os.path.join(d, "eval_traj", "traj_pairs.csv")
    gt = None
    if os.path.exists(pairs):
        p = np.genfromtxt(pairs, delimiter=",", names=True)
        gt = np.stack([p["gt_x"], p["gt_y"], p["gt_z"]], axis=1)
        # In the ground truth's frame: the aligned estimate, and the odometry moved by the same
        # rigid alignment (both start in the first camera's frame), so the plot shows the drift
        # that the correction removed.
        aligned = np.stack([p["est_x"], p["est_y"], p["est_z"]], axis=1)
        if vo is not None and len(vo) == len(est) == len(aligned):
            vo = apply_rigid(rigid_fit(est, aligned), vo)
        else:
            vo = None
        est = aligned
    ref = gt if gt is not None else est
    axes = np.argsort(-np.ptp(ref, axis=0))[:2]
    names = "xyz"
    fig, ax = plt.subplots(figsize=(6, 6))
    if gt is not None:
        ax.plot(gt[:, axes[0]], gt[:, axes[1]], label="ground truth", color="black")
    if vo is not None:
        ax.plot(vo[:, axes[0]], vo[:, axes[1]], label="odometry only", color="tab:gray", ls="--")
    ax.plot(est[:, axes[0]], est[:, axes[1]], label="final (BA-corrected)", color="tab:red")
    ax.plot(est[0, axes[0]], est[0, axes[1]], "go", label="start")
    ax.set_xlabel(names[axes[0]] + " [m]")
    ax.set_ylabel(names[axes[1]] + " [m]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(alpha=0.3)
    ax.legend()
    ax.set_title("Trajectory, top view")
    save(fig, os.path.join(d, "trajectory.png"))


def main():
    if len(sys.argv) != 3 or sys.argv[1] not in ("surface", "traj", "run"):
        sys.stderr.write(__doc__)
        return 2
    {"surface": surface, "traj": traj, "run": run}[sys.argv[1]](sys.argv[2])
    return 0


if __name__ == "__main__":
    sys.exit(main())
