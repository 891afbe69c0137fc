#!/usr/bin/python3
"""Renders a PLY mesh written by dualgrid to a PNG (matplotlib, flat-shaded faces coloured by
their vertices' colours, or by height when the mesh has none).

  render_mesh.py MESH.ply OUT.png [--elev DEG] [--azim DEG] [--max-faces N]
"""
import argparse
import os

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from mpl_toolkits.mplot3d.art3d import Poly3DCollection  # noqa: E402

TYPES = {"float": "f4", "float32": "f4", "double": "f8", "uchar": "u1", "uint8": "u1",
         "int": "i4", "int32": "i4", "uint": "u4", "short": "i2", "ushort": "u2", "char": "i1"}


def read_ply(path):
    with open(path, "rb") as f:
        data = f.read()
    end = data.index(b"end_header\n") + len(b"end_header\n")
    header = data[:end].decode("ascii").splitlines()
    if "format binary_little_endian 1.0" not in header:
        raise SystemExit(f"{path}: only binary little-endian PLY is supported by this preview script")
    elements, current = [], None
    for line in header:
        parts = line.split()
        if parts[:1] == ["element"]:
            current = {"name": parts[1], "count": int(parts[2]), "props": []}
            elements.append(current)
        elif parts[:1] == ["property"]:
            current["props"].append(parts[1:])
    offset, vertices, faces = end, None, None
    for el in elements:
        if el["name"] == "vertex":
            dtype = np.dtype([(p[1], "<" + TYPES[p[0]]) for p in el["props"]])
            vertices = np.frombuffer(data, dtype=dtype, count=el["count"], offset=offset)
            offset += dtype.itemsize * el["count"]
        elif el["name"] == "face":
            # dualgrid writes triangles only: uchar 3 then three int32.
            dtype = np.dtype([("n", "u1"), ("i", "<i4", 3)])
            faces = np.frombuffer(data, dtype=dtype, count=el["count"], offset=offset)["i"]
            offset += dtype.itemsize * el["count"]
    return vertices, faces


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("mesh")
    ap.add_argument("out")
    ap.add_argument("--elev", type=float, default=-60.0)
    ap.add_argument("--azim", type=float, default=-90.0)
    ap.add_argument("--max-faces", type=int, default=400000)
    a = ap.parse_args()
    v, f = read_ply(a.mesh)
    xyz = np.stack([v["x"], v["y"], v["z"]], axis=1)
    if len(f) > a.max_faces:
        f = f[np.random.default_rng(0).choice(len(f), a.max_faces, replace=False)]
    tris = xyz[f]
    if "red" in v.dtype.names:
        rgb = np.stack([v["red"], v["green"], v["blue"]], axis=1).astype(float) / 255.0
        colours = rgb[f].mean(axis=1)
    else:
        h = tris[:, :, 2].mean(axis=1)
        colours = plt.cm.viridis((h - h.min()) / max(np.ptp(h), 1e-9))
    fig = plt.figure(figsize=(10, 8))
    ax = fig.add_subplot(111, projection="3d")
    ax.add_collection3d(Poly3DCollection(tris, facecolors=colours, linewidths=0))
    lo, hi = xyz.min(axis=0), xyz.max(axis=0)
    c, r = (lo + hi) / 2, (hi - lo).max() / 2
    ax.set_xlim(c[0] - r, c[0] + r)
    ax.set_ylim(c[1] - r, c[1] + r)
    ax.set_zlim(c[2] - r, c[2] + r)
    ax.view_init(elev=a.elev, azim=a.azim)
    ax.set_axis_off()
    tmp = a.out + ".tmp.png"
    fig.savefig(tmp, dpi=100, bbox_inches="tight")
    os.replace(tmp, a.out)


if __name__ == "__main__":
    main()
