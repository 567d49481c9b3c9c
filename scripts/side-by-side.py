#!/usr/bin/env python3
"""Crops the same square out of two isocast PNG images, scales each crop up by a whole factor
(nearest neighbour, so pixels stay pixels) and writes them side by side, with a 4-pixel gap,
as one PNG. Python's standard library only.

    scripts/side-by-side.py LEFT.png RIGHT.png X Y SIZE SCALE OUT.png

X, Y: the crop's top-left pixel; SIZE: its side in pixels; SCALE: the factor.
"""
import sys

from pngio import read_png, write_png


def main():
    if len(sys.argv) != 8:
        sys.exit(__doc__)
    left, right, x, y, size, scale, out = sys.argv[1:]
    x, y, size, scale = int(x), int(y), int(size), int(scale)
    gap = bytes([255, 255, 255] * 4)
    crops = []
    for path in (left, right):
        w, h, rows = read_png(path)
        if x + size > w or y + size > h:
            sys.exit(f"{path}: the crop leaves the {w}x{h} image")
        crop = []
        for r in rows[y:y + size]:
            line = b"".join(r[3 * i:3 * i + 3] * scale for i in range(x, x + size))
            crop.extend([line] * scale)
        crops.append(crop)
    rows = [a + gap + b for a, b in zip(*crops)]
    write_png(out, 2 * size * scale + 4, rows)


if __name__ == "__main__":
    main()
