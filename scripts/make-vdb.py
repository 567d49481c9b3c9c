#!/usr/bin/python3
"""Makes OpenVDB level sets with OpenVDB's own tools (the pyopenvdb module of Debian's
python3-openvdb package), for isocast's tests and for trying `.vdb` fields.

    make-vdb.py sphere OUT.vdb [--radius R] [--center X,Y,Z] [--voxel V] [--half-width W]
                               [FRAME] [--half]
    make-vdb.py ball OUT.vdb [--radius R] [--center X,Y,Z] [--voxel V] [--half-width W] [FRAME]
    make-vdb.py mesh IN.off OUT.vdb [--resolution N] [--half-width W]

    FRAME: [--scale X,Y,Z] [--shear S,AXIS0,AXIS1]... [--rotate AXIS,DEG]... [--translate X,Y,Z]

`sphere` is OpenVDB's createLevelSetSphere, made in index space; the FRAME options then give
the grid a new transform: voxel size V (or the per-axis `--scale`, a negative one flipping its
axis), then each shear and rotation (right-handed, about a world axis) in the order given, then
the translation, each accumulated by OpenVDB's own Transform. A transform that only scales and
translates is written as OpenVDB's scale-translate map; any other as its AffineMap. The
sphere's centre in the world is where that transform puts index center / V; it stays a sphere
for a uniform scale, flips and rotations.
`ball` makes the sphere of the world (center and radius in world units) on any such frame,
sheared or with unequal voxels included, through OpenVDB's mesh-to-volume of a finely
triangulated sphere (an icosphere of 20480 faces, within 0.001 R of the sphere).
`mesh` reads an OFF triangle mesh and converts it with OpenVDB's mesh-to-volume
(createLevelSetFromPolygons), with a voxel size of the longest side of the mesh's bounding box
over N - 1 (as `isocast`'s mesh fields choose it) and the transform's origin at world 0.
`sphere` and `ball` end with one JSON line: the sphere's world centre and radius, and the
transform's type and matrix (OpenVDB's row-vector form: world = (i, j, k, 1) M).
"""

import argparse
import json
import math
import sys

import numpy as np
import pyopenvdb as vdb


def vec3(s):
    v = [float(x) for x in s.split(",")]
    if len(v) != 3:
        raise argparse.ArgumentTypeError(f"expected X,Y,Z, found {s!r}")
    return tuple(v)


def shear(s):
    parts = s.split(",")
    if len(parts) != 3 or parts[1].upper() not in "XYZ" or parts[2].upper() not in "XYZ":
        raise argparse.ArgumentTypeError(f"expected S,AXIS0,AXIS1 (axes x, y, z), found {s!r}")
    return float(parts[0]), parts[1].upper(), parts[2].upper()


def rotation(s):
    parts = s.split(",")
    if len(parts) != 2 or parts[0].upper() not in ("X", "Y", "Z"):
        raise argparse.ArgumentTypeError(f"expected AXIS,DEG (axis x, y or z), found {s!r}")
    return parts[0].upper(), float(parts[1])


def frame_options(p):
    p.add_argument("--scale", type=vec3, help="voxel size per axis (instead of --voxel)")
    p.add_argument("--shear", type=shear, action="append", default=[])
    p.add_argument("--rotate", type=rotation, action="append", default=[])
    p.add_argument("--translate", type=vec3)


def transform(a):
    """OpenVDB's linear transform from the FRAME options, accumulated in their order."""
    t = vdb.createLinearTransform(voxelSize=1.0)
    t.scale(a.scale if a.scale else (a.voxel,) * 3)
    axis = {"X": vdb.Axis.X, "Y": vdb.Axis.Y, "Z": vdb.Axis.Z}
    for s, a0, a1 in a.shear:
        t.shear(s, axis[a0], axis[a1])
    for ax, deg in a.rotate:
        t.rotate(math.radians(deg), axis[ax])
    if a.translate:
        t.translate(a.translate)
    return t


def icosphere(center, radius, subdivisions=5):
    """Vertices and triangles of a sphere: an icosahedron subdivided, pushed onto the sphere."""
    g = (1 + 5 ** 0.5) / 2
    verts = [(-1, g, 0), (1, g, 0), (-1, -g, 0), (1, -g, 0), (0, -1, g), (0, 1, g),
             (0, -1, -g), (0, 1, -g), (g, 0, -1), (g, 0, 1), (-g, 0, -1), (-g, 0, 1)]
    verts = [np.array(v, dtype=np.float64) / np.linalg.norm(v) for v in verts]
    tris = [(0, 11, 5), (0, 5, 1), (0, 1, 7), (0, 7, 10), (0, 10, 11), (1, 5, 9), (5, 11, 4),
            (11, 10, 2), (10, 7, 6), (7, 1, 8), (3, 9, 4), (3, 4, 2), (3, 2, 6), (3, 6, 8),
            (3, 8, 9), (4, 9, 5), (2, 4, 11), (6, 2, 10), (8, 6, 7), (9, 8, 1)]
    for _ in range(subdivisions):
        mid = {}

        def middle(i, j):
            key = (min(i, j), max(i, j))
            if key not in mid:
                m = verts[i] + verts[j]
                verts.append(m / np.linalg.norm(m))
                mid[key] = len(verts) - 1
            return mid[key]

        new = []
        for a, b, c in tris:
            ab, bc, ca = middle(a, b), middle(b, c), middle(c, a)
            new += [(a, ab, ca), (b, bc, ab), (c, ca, bc), (ab, bc, ca)]
        tris = new
    return np.array(verts) * radius + np.array(center), np.array(tris, dtype=np.int32)


def read_off(path):
    """Vertices and triangles of an OFF file (polygons are fanned into triangles)."""
    with open(path) as f:
        words = []
        for line in f:
            line = line.split("#", 1)[0].split()
            words.extend(line)
    if not words or words[0] != "OFF":
        sys.exit(f"{path}: not an OFF file")
    nv, nf = int(words[1]), int(words[2])
    at = 4
    verts = np.array(words[at:at + 3 * nv], dtype=np.float64).reshape(nv, 3)
    at += 3 * nv
    tris = []
    for _ in range(nf):
        n = int(words[at])
        idx = [int(w) for w in words[at + 1:at + 1 + n]]
        at += 1 + n
        for k in range(1, n - 1):
            tris.append((idx[0], idx[k], idx[k + 1]))
    return verts, np.array(tris, dtype=np.int32)


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    sub = p.add_subparsers(dest="cmd", required=True)
    for cmd in ("sphere", "ball"):
        s = sub.add_parser(cmd)
        s.add_argument("out")
        s.add_argument("--radius", type=float, default=3.0)
        s.add_argument("--center", type=vec3, default=(5.0, 5.0, 5.0))
        s.add_argument("--voxel", type=float, default=0.25)
        s.add_argument("--half-width", type=float, default=3.0)
        frame_options(s)
        if cmd == "sphere":
            s.add_argument("--half", action="store_true", help="store the values as half floats")
    m = sub.add_parser("mesh")
    m.add_argument("off")
    m.add_argument("out")
    m.add_argument("--resolution", type=int, default=128)
    m.add_argument("--half-width", type=float, default=3.0)
    a = p.parse_args()

    if a.cmd == "sphere":
        g = vdb.createLevelSetSphere(radius=a.radius, center=a.center, voxelSize=a.voxel,
                                     halfWidth=a.half_width)
        if a.translate or a.scale or a.shear or a.rotate:
            g.transform = transform(a)
        g.saveFloatAsHalf = a.half
        g.name = "sphere"
        centre = g.transform.indexToWorld(tuple(c / a.voxel for c in a.center))
    elif a.cmd == "ball":
        verts, tris = icosphere(a.center, a.radius)
        g = vdb.FloatGrid.createLevelSetFromPolygons(verts, triangles=tris, transform=transform(a),
                                                     halfWidth=a.half_width)
        g.name = "ball"
        centre = a.center
    else:
        verts, tris = read_off(a.off)
        size = (verts.max(axis=0) - verts.min(axis=0)).max()
        voxel = size / (a.resolution - 1)
        t = vdb.createLinearTransform(voxelSize=voxel)
        g = vdb.FloatGrid.createLevelSetFromPolygons(verts, triangles=tris, transform=t,
                                                     halfWidth=a.half_width)
        g.name = "surface"
    vdb.write(a.out, grids=[g])
    print(f"{a.out}: {g.activeVoxelCount()} active voxels in {g.leafCount()} leaves, "
          f"background {g.background}, active index box {g.evalActiveVoxelBoundingBox()}")
    if a.cmd != "mesh":
        t = g.transform
        rows = [list(t.indexToWorld(e)) for e in [(1, 0, 0), (0, 1, 0), (0, 0, 1), (0, 0, 0)]]
        matrix = [[x - o for x, o in zip(r, rows[3])] + [0.0] for r in rows[:3]] + [rows[3] + [1.0]]
        print(json.dumps({"centre": list(centre), "radius": a.radius, "map": t.typeName,
                          "matrix": matrix}))


if __name__ == "__main__":
    main()
