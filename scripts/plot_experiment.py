#!/usr/bin/python3
"""Plots of `dualgrid experiment` (docs/experiments.md).

usage: plot_experiment.py convergence DIR   -> DIR/convergence.png from DIR/convergence.csv
       plot_experiment.py farsighted DIR    -> DIR/farsighted.png from DIR/farsighted_profile.csv
       plot_experiment.py pose_noise DIR    -> DIR/pose_noise.png from DIR/pose_noise.csv

Needs matplotlib (python3-matplotlib); exits 1 with a one-line message when it is missing.
"""
import csv
import os
import sys


def read_csv(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def save(fig, path):
    tmp = path + ".tmp.png"
    fig.savefig(tmp, dpi=120)
    os.replace(tmp, path)


def convergence(plt, out_dir):
    rows = read_csv(os.path.join(out_dir, "convergence.csv"))
    n = [int(r["instances"]) for r in rows]
    names = [k[: -len("_error_voxels")] for k in rows[0] if k.endswith("_error_voxels")]
    fig, ax = plt.subplots(figsize=(7, 4.2))
    styles = ["-", "--", "-", ":"]
    for i, name in enumerate(names):
        ax.plot(n, [float(r[name + "_error_voxels"]) for r in rows], styles[i % len(styles)],
                label=name, lw=1.4)
    ax.axhline(1.0, color="grey", ls="--", lw=0.8, label="1 voxel")
    ax.set_yscale("log")
    ax.set_xlabel("instances fused")
    ax.set_ylabel("mean |zero crossing - truth| (voxels)")
    ax.set_title("Convergence on the piecewise signal")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    fig.tight_layout()
    save(fig, os.path.join(out_dir, "convergence.png"))


def farsighted(plt, out_dir):
    rows = read_csv(os.path.join(out_dir, "farsighted_profile.csv"))
    scenarios = []
    for r in rows:
        if r["scenario"] not in scenarios:
            scenarios.append(r["scenario"])
    columns = [k for k in rows[0] if k not in ("scenario", "x_m")]
    fig, axes = plt.subplots(1, len(scenarios), figsize=(6 * len(scenarios), 4), sharey=True)
    if len(scenarios) == 1:
        axes = [axes]
    for ax, s in zip(axes, scenarios):
        sub = [r for r in rows if r["scenario"] == s]
        x = [float(r["x_m"]) for r in sub]
        fused = 0
        for c in columns:
            y = [float(r[c]) if r[c] not in ("", "nan", "-nan") else float("nan") for r in sub]
            if c.endswith("_alone"):
                style = ":"
            else:
                style = "--" if fused % 2 else "-"  # rls (alpha = 1) lies on weighted
                fused += 1
            ax.plot(x, y, style, label=c, lw=1.2)
        ax.axhline(0.0, color="black", lw=0.8)
        ax.set_title(s.replace("_", " "))
        ax.set_xlabel("x on the wall (m)")
        ax.grid(True, alpha=0.3)
    axes[0].set_ylabel("zero crossing beyond the wall (voxels)")
    axes[-1].legend(fontsize=8)
    fig.tight_layout()
    save(fig, os.path.join(out_dir, "farsighted.png"))


def pose_noise(plt, out_dir):
    rows = read_csv(os.path.join(out_dir, "pose_noise.csv"))
    names = []
    for r in rows:
        if r["integrator"] not in names:
            names.append(r["integrator"])
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    for ax, column, label in ((axes[0], "accuracy_mean_m", "mean"), (axes[1], "accuracy_p90_m", "p90")):
        for i, name in enumerate(names):
            for weights, prefix, style, text in (("plain", "", "--", "plain"),
                                                 ("pose_aware", "", "-", "pose-aware"),
                                                 ("pose_aware", "masked_", ":", "pose-aware, mesh W_min")):
                sub = [r for r in rows if r["integrator"] == name and r["weights"] == weights]
                ax.plot([float(r["sigma_t_cm"]) for r in sub],
                        [1e3 * float(r[prefix + column]) for r in sub], style, marker="o",
                        color="C%d" % i, label="%s, %s" % (name, text), lw=1.4)
        ax.set_xlabel("translation sigma of the noisy frames (cm)")
        ax.set_ylabel("surface accuracy %s (mm)" % label)
        ax.grid(True, alpha=0.3)
    axes[0].set_title("Injected pose noise: mean error")
    axes[1].set_title("90th percentile")
    axes[0].legend(fontsize=8)
    fig.tight_layout()
    save(fig, os.path.join(out_dir, "pose_noise.png"))


def main():
    if len(sys.argv) != 3 or sys.argv[1] not in ("convergence", "farsighted", "pose_noise"):
        print(__doc__.strip().splitlines()[2], file=sys.stderr)
        return 2
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("plot_experiment.py: matplotlib is not installed (python3-matplotlib)", file=sys.stderr)
        return 1
    {"convergence": convergence, "farsighted": farsighted, "pose_noise": pose_noise}[sys.argv[1]](plt, sys.argv[2])
    return 0


if __name__ == "__main__":
    sys.exit(main())
