#!/usr/bin/python3
"""Writes a KITTI pose file that drives one small loop many times (docs/benchmarks.md "11 laps").

The bounded-area memory run of issue 7: the explored area stays one loop however long the run,
so whatever grows with the frame count is per-frame state, not the map. The path is a rounded
rectangle (straights of --length and --width metres, corners of --radius), driven
counter-clockwise at --step metres per frame; poses are in KITTI's camera axes (x right, y down,
z forward, the ground in the x-z plane), which `dualgrid synth --trajectory FILE` maps onto the
street.

  /usr/bin/python3 scripts/laps_trajectory.py --frames 5015 --out laps.txt
"""
import argparse
import math
import sys


def path_point(s, lx, ly, r):
    """Position (x, y) and heading on the rounded rectangle at arc length s (street ground plane)."""
    arc = 0.5 * math.pi * r
    perimeter = 2 * lx + 2 * ly + 4 * arc
    s = math.fmod(s, perimeter)
    x, y, heading = 0.0, 0.0, 0.0
    for k, length in enumerate([lx, arc, ly, arc, lx, arc, ly, arc]):
        step = min(s, length)
        if k % 2 == 0:
            x += step * math.cos(heading)
            y += step * math.sin(heading)
        else:
            # Left turn: the centre lies r to the left of the heading.
            cx, cy = x - r * math.sin(heading), y + r * math.cos(heading)
            heading += step / r
            x, y = cx + r * math.sin(heading), cy - r * math.cos(heading)
        s -= step
        if s <= 0:
            break
    return x, y, heading


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, required=True, help="poses to write")
    ap.add_argument("--step", type=float, default=1.0, help="metres per frame (default 1)")
    ap.add_argument("--length", type=float, default=100.0, help="long straights, m (default 100)")
    ap.add_argument("--width", type=float, default=40.0, help="short straights, m (default 40)")
    ap.add_argument("--radius", type=float, default=25.0, help="corner radius, m (default 25)")
    ap.add_argument("--out", required=True, help="KITTI pose file to write")
    a = ap.parse_args()
    if a.frames < 2 or a.step <= 0 or a.length <= 0 or a.width <= 0 or a.radius <= 0:
        sys.exit("laps_trajectory: --frames must be >= 2 and the lengths > 0")
    with open(a.out, "w") as f:
        for i in range(a.frames):
            x, y, h = path_point(i * a.step, a.length, a.width, a.radius)
            # Street (x forward at heading 0, y left) to KITTI (z forward, x right, y down).
            kx, kz = -y, x
            c, s = math.cos(h), math.sin(h)
            # Columns: camera x (right), y (down), z (forward) in KITTI world axes.
            rows = [[c, 0.0, -s, kx], [0.0, 1.0, 0.0, 0.0], [s, 0.0, c, kz]]
            f.write(" ".join(f"{v:.9e}" for row in rows for v in row) + "\n")
    perimeter = 2 * a.length + 2 * a.width + 2 * math.pi * a.radius
    print(f"laps_trajectory: {a.frames} poses, loop {perimeter:.1f} m, "
          f"{(a.frames - 1) * a.step / perimeter:.2f} laps -> {a.out}")


if __name__ == "__main__":
    main()
