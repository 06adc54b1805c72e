#!/usr/bin/env python3
"""Writes scenes/small-objects.toml: 400 small spheres, each 1 to 3 pixels wide at
512 x 512, scattered over a matte wall, for the object-inclusion test ("no small
object lost"). Deterministic: the same file every run.

Usage: python3 scenes/small-objects.py > scenes/small-objects.toml
"""
import math
import random

W = H = 512
FOV = 40.0
DIST = 10.0  # camera to wall
COUNT = 400

rng = random.Random(1989)
# A pixel's width at distance d: 2 d tan(fov / 2) / W.
pixel = lambda d: 2 * d * math.tan(math.radians(FOV / 2)) / W
half = DIST * math.tan(math.radians(FOV / 2)) * 0.95

print("# scenes/small-objects.toml, written by scenes/small-objects.py: 400 small spheres,")
print("# each 1 to 3 pixels wide at 512 x 512, over a matte wall (the inclusion test's case).")
print(f"""
[camera]
from = [0, 0, {DIST}]
at = [0, 0, 0]
up = [0, 1, 0]
fov = {FOV}
size = [{W}, {H}]

[image]
background = [0.05, 0.05, 0.08]

[materials.wall]
color = [0.45, 0.42, 0.40]
kd = 0.9

[materials.bead]
color = [0.95, 0.75, 0.25]
kd = 0.7
ks = 0.3
shine = 60

[[lights]]
position = [0.3, 0.2, 10.5]  # beside the eye: the beads hide their own shadows
color = [1, 1, 1]

[[polygons]]
material = "wall"
vertices = [[-6, -6, -1], [6, -6, -1], [6, 6, -1], [-6, 6, -1]]
""")
for _ in range(COUNT):
    # Between the camera and the wall; the size in pixels is drawn first.
    z = rng.uniform(-0.5, 4.0)
    d = DIST - z
    width_px = rng.uniform(1.0, 3.0)
    r = width_px * pixel(d) / 2
    s = d / DIST
    x, y = rng.uniform(-half, half) * s, rng.uniform(-half, half) * s
    print(f'[[spheres]]\nmaterial = "bead"\ncenter = [{x:.4f}, {y:.4f}, {z:.4f}]\nradius = {r:.5f}\n')
