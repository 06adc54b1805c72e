#!/usr/bin/env python3
"""Where a merged farm frame differs from the one-machine render, and by how much.

Usage: bench/tile-borders.py PLANDIR MERGED.png ONE.png [CELL]

Prints the pixels that differ (count, share of the frame, largest difference
of a channel in 8-bit steps) and the share of them within CELL pixels (default
16, a root cell) of a border between two tiles. Reads 8-bit RGB PNGs itself
(no imaging library needed)."""
import json, struct, sys, zlib


def read_png(path):
    data = open(path, "rb").read()
    assert data[:8] == b"\x89PNG\r\n\x1a\n", f"{path}: not a PNG"
    pos, idat, w = 8, b"", 0
    while pos < len(data):
        n, kind = struct.unpack(">I4s", data[pos:pos + 8])
        body = data[pos + 8:pos + 8 + n]
        if kind == b"IHDR":
            w, h, depth, colour = struct.unpack(">IIBB", body[:10])
            assert (depth, colour) == (8, 2), f"{path}: expected 8-bit RGB"
        elif kind == b"IDAT":
            idat += body
        pos += 12 + n
    raw, stride, rows, prev = zlib.decompress(idat), w * 3, [], bytearray(w * 3)
    for y in range(h):
        f, line = raw[y * (stride + 1)], bytearray(raw[y * (stride + 1) + 1:(y + 1) * (stride + 1)])
        for i in range(stride):
            a = line[i - 3] if i >= 3 else 0
            b, c = prev[i], prev[i - 3] if i >= 3 else 0
            if f == 1: line[i] = (line[i] + a) & 255
            elif f == 2: line[i] = (line[i] + b) & 255
            elif f == 3: line[i] = (line[i] + (a + b) // 2) & 255
            elif f == 4:
                p = a + b - c
                pa, pb, pc = abs(p - a), abs(p - b), abs(p - c)
                line[i] = (line[i] + (a if pa <= pb and pa <= pc else b if pb <= pc else c)) & 255
        rows.append(line)
        prev = line
    return w, h, rows


plan_dir, merged, one = sys.argv[1:4]
cell = int(sys.argv[4]) if len(sys.argv) > 4 else 16
plan = json.load(open(f"{plan_dir}/plan.json"))
w, h, a = read_png(merged)
_, _, b = read_png(one)
# Distance to the nearest border between tiles, per pixel, through the tiles' edges inside the frame.
xs = {t["origin"][0] for t in plan["tiles"] if t["origin"][0] > 0}
ys = {t["origin"][1] for t in plan["tiles"] if t["origin"][1] > 0}
def near(x, y):
    for t in plan["tiles"]:
        (x0, y0), (tw, th) = t["origin"], t["size"]
        if x0 <= x < x0 + tw and y0 <= y < y0 + th:
            d = []
            if x0 > 0: d.append(x - x0)
            if x0 + tw < w: d.append(x0 + tw - 1 - x)
            if y0 > 0: d.append(y - y0)
            if y0 + th < h: d.append(y0 + th - 1 - y)
            return bool(d) and min(d) < cell
    return False
diff, worst, by_border = 0, 0, 0
for y in range(h):
    ra, rb = a[y], b[y]
    if ra == rb:
        continue
    for x in range(w):
        d = max(abs(ra[3 * x + k] - rb[3 * x + k]) for k in range(3))
        if d:
            diff += 1
            worst = max(worst, d)
            by_border += near(x, y)
share = by_border / diff if diff else 1.0
print(f"differ {diff} px ({100 * diff / (w * h):.3f}% of the frame), largest {worst}/255, "
      f"{100 * share:.1f}% of them within {cell} px of a tile border")
