#!/usr/bin/python3
"""Makes OpenVDB level sets with OpenVDB's own tools (the pyopenvdb module of Debian's
python3-openvdb package), for isocast's tests and for trying `.vdb` fields.

    make-vdb.py sphere OUT.vdb [--radius R] [--center X,Y,Z] [--voxel V] [--half-width W]
                               [--translate X,Y,Z] [--half]
    make-vdb.py mesh IN.off OUT.vdb [--resolution N] [--half-width W]

`sphere` is OpenVDB's createLevelSetSphere; `--translate` then moves the grid's transform
(a UniformScaleTranslateMap), so the sphere's centre in the world is center + translate.
`mesh` reads an OFF triangle mesh and converts it with OpenVDB's mesh-to-volume
(createLevelSetFromPolygons), with a voxel size of the longest side of the mesh's bounding box
over N - 1 (as `isocast`'s mesh fields choose it) and the transform's origin at world 0.
"""

import argparse
import sys

import numpy as np
import pyopenvdb as vdb


def vec3(s):
    v = [float(x) for x in s.split(",")]
    if len(v) != 3:
        raise argparse.ArgumentTypeError(f"expected X,Y,Z, found {s!r}")
    return tuple(v)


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
    s = sub.add_parser("sphere")
    s.add_argument("out")
    s.add_argument("--radius", type=float, default=3.0)
    s.add_argument("--center", type=vec3, default=(5.0, 5.0, 5.0))
    s.add_argument("--voxel", type=float, default=0.25)
    s.add_argument("--half-width", type=float, default=3.0)
    s.add_argument("--translate", type=vec3)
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
        if a.translate:
            t = vdb.createLinearTransform(voxelSize=a.voxel)
            t.translate(a.translate)
            g.transform = t
        g.saveFloatAsHalf = a.half
        g.name = "sphere"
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


if __name__ == "__main__":
    main()
