#!/usr/bin/env python3
"""Draws isocast time maps (`render --time-map F.pfm`: per pixel the nanoseconds its packet
took) side by side on one colour scale, as one PNG, so that where each structure or traversal
spends its time can be compared at a glance. Python's standard library only.

    scripts/time-maps.py OUT.png MAP.pfm [MAP.pfm ...]

The scale is logarithmic, from the 0.1th percentile of the times over all maps (black) through
red and yellow to the 99.9th (white), times beyond clamped; a pixel no packet traced (0) is
dark blue. Under the maps is the scale
bar, from the smallest time at its left to the largest at its right; the range is printed.
"""
import math
import struct
import sys

from pngio import write_png


def read_pfm(path):
    """Width, height and the values of a one-channel PFM, top row first."""
    data = open(path, "rb").read()
    parts = data.split(b"\n", 3)
    if parts[0].strip() != b"Pf":
        sys.exit(f"{path}: not a one-channel PFM")
    w, h = (int(x) for x in parts[1].split())
    scale = float(parts[2])
    fmt = "<" if scale < 0 else ">"
    vals = struct.unpack(f"{fmt}{w * h}f", parts[3][:4 * w * h])
    rows = [vals[y * w:(y + 1) * w] for y in range(h)]
    return w, h, rows[::-1]  # PFM stores the bottom row first


def colour(t):
    """Black, red, yellow, white along t in [0, 1]."""
    r = min(1.0, 3 * t)
    g = min(1.0, max(0.0, 3 * t - 1))
    b = min(1.0, max(0.0, 3 * t - 2))
    return bytes(int(255 * c + 0.5) for c in (r, g, b))


def main():
    if len(sys.argv) < 3:
        sys.exit(__doc__)
    out, paths = sys.argv[1], sys.argv[2:]
    maps = [read_pfm(p) for p in paths]
    if len({(w, h) for w, h, _ in maps}) != 1:
        sys.exit("the maps differ in size")
    w, h = maps[0][0], maps[0][1]
    times = [v for _, _, rows in maps for r in rows for v in r if v > 0]
    if not times:
        sys.exit("no pixel was traced")
    # From the 0.1th to the 99.9th percentile: a packet the host preempted would set the scale.
    times.sort()
    lo = math.log(times[len(times) // 1000])
    hi = math.log(times[len(times) - 1 - len(times) // 1000])
    span = max(hi - lo, 1e-9)
    none, gap = bytes([10, 10, 40]), bytes([255, 255, 255] * 4)
    rows = []
    for y in range(h):
        line = b""
        for i, (_, _, m) in enumerate(maps):
            line += gap if i else b""
            line += b"".join(
                colour(min(1.0, max(0.0, (math.log(v) - lo) / span))) if v > 0 else none
                for v in m[y])
        rows.append(line)
    width = len(rows[0]) // 3
    rows += [bytes([255, 255, 255] * width)] * 4
    bar = b"".join(colour(x / max(width - 1, 1)) for x in range(width))
    rows += [bar] * 12
    write_png(out, width, rows)
    print(f"{out}: {len(maps)} maps, scale {math.exp(lo):.0f} to {math.exp(hi):.0f} ns a packet")


if __name__ == "__main__":
    main()
