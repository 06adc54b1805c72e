#!/usr/bin/env python3
"""Writes the secondary inclusion test's scenes: small objects that show in an image
only through the rays a surface sends on, their shadows and their reflections,
none of which the paper's inclusion test (of the eye rays) can see.

- scenes/small-shadows.toml: 160 beads and 40 thin rods over a matte floor, most
  above and beside the view, under two point lights: shadows 1 to 4 pixels wide.
- scenes/small-mirror.toml: a flat mirror and a chrome ball facing the camera, and
  150 beads behind and around the camera, seen only in them.
- scenes/small-soft.toml: beads over a polished floor under an area light (3 x 3
  points) and a point light: soft, small shadows and faint reflections.

Deterministic: the same files every run.

Usage: python3 scenes/shadows-mirrors.py   (from the repository root)
"""
import math
import random

W = H = 512
FOV = 40.0


def pixel(d):
    """A pixel's width at distance d."""
    return 2 * d * math.tan(math.radians(FOV / 2)) / W


def header(out, title, eye, at, background, ambient):
    out.append(f"# {title}\n# Written by scenes/shadows-mirrors.py; see there.\n")
    out.append(f"""[camera]
from = {eye}
at = {at}
up = [0, 1, 0]
fov = {FOV}
size = [{W}, {H}]

[image]
background = {background}
ambient = {ambient}
""")


def material(out, name, color, kd, ks=None, shine=None):
    lines = [f"[materials.{name}]", f"color = {color}", f"kd = {kd}"]
    lines += [f"ks = {ks}"] * (ks is not None) + [f"shine = {shine}"] * (shine is not None)
    out.append("\n".join(lines) + "\n")


def light(out, position, color):
    out.append(f"[[lights]]\nposition = {position}\ncolor = {color}\n")


def sphere(out, material, c, r):
    out.append(f'[[spheres]]\nmaterial = "{material}"\ncenter = [{c[0]:.4f}, {c[1]:.4f}, {c[2]:.4f}]\nradius = {r:.5f}\n')


def floor(out, material, half, y=0.0):
    out.append(f"""[[polygons]]
material = "{material}"
vertices = [[{-half}, {y}, {half}], [{half}, {y}, {half}], [{half}, {y}, {-half}], [{-half}, {y}, {-half}]]
""")


def shadows():
    rng = random.Random(2024)
    out = []
    header(out, "Small objects over a lit floor, most out of view: shadows 1 to 4 pixels wide.",
           [0, 7, 9], [0, 0, 0], [0.05, 0.05, 0.08], [0.08, 0.08, 0.08])
    material(out, "floor", [0.85, 0.82, 0.75], 0.9)
    material(out, "bead", [0.9, 0.3, 0.2], 0.8)
    light(out, [3, 40, 6], [0.7, 0.7, 0.7])
    light(out, [-25, 14, -4], [0.45, 0.45, 0.5])
    floor(out, "floor", 30)
    for k in range(160):
        # Over the visible floor (about 9 by 7 units around the origin), from just
        # above it to well above the view; the shadow's width is set in pixels.
        x, z = rng.uniform(-4.5, 4.5), rng.uniform(-4.0, 3.0)
        y = rng.uniform(0.3, 9.0)
        width_px = rng.uniform(1.0, 4.0)
        d = math.dist((x, 0, z), (0, 7, 9))
        sphere(out, "bead", (x, y, z), width_px * pixel(d) / 2)
    for k in range(40):
        x, z = rng.uniform(-4.5, 4.5), rng.uniform(-4.0, 3.0)
        y = rng.uniform(1.0, 8.0)
        d = math.dist((x, 0, z), (0, 7, 9))
        r = rng.uniform(0.6, 1.5) * pixel(d) / 2
        a = rng.uniform(0, math.pi)
        dx, dz = 0.4 * math.cos(a), 0.4 * math.sin(a)
        out.append(f"""[[cylinders]]
material = "bead"
base = [{x - dx:.4f}, {y:.4f}, {z - dz:.4f}]
apex = [{x + dx:.4f}, {y:.4f}, {z + dz:.4f}]
radius = {r:.5f}
""")
    return out


def mirror():
    rng = random.Random(77)
    out = []
    eye = (0.0, 1.5, 8.0)
    header(out, "A flat mirror and a chrome ball, and small beads seen only in them.",
           list(eye), [0, 1.5, 0], [0.1, 0.12, 0.2], [0.1, 0.1, 0.1])
    material(out, "floor", [0.5, 0.55, 0.5], 0.9)
    material(out, "mirror", [0.9, 0.9, 0.95], 0.1, 0.85, 200)
    material(out, "chrome", [0.8, 0.8, 0.85], 0.1, 0.8, 200)
    material(out, "bead", [0.95, 0.8, 0.2], 0.8, 0.1, 40)
    light(out, [4, 9, 12], [0.9, 0.9, 0.9])
    floor(out, "floor", 30, y=-0.5)
    out.append("""[[polygons]]
material = "mirror"
vertices = [[-6, -0.5, -2], [6, -0.5, -2], [6, 5, -2], [-6, 5, -2]]
""")
    sphere(out, "chrome", (2.2, 0.5, 1.0), 1.0)
    for k in range(150):
        # Behind and beside the camera, where the mirror shows them: the distance
        # seen through the mirror sets the size in pixels.
        z = rng.uniform(8.5, 16.0)
        x, y = rng.uniform(-5.0, 5.0) * (z + 2) / 10, rng.uniform(-0.2, 3.5)
        d = (eye[2] + 2) + (z + 2)
        sphere(out, "bead", (x, y, z), rng.uniform(1.0, 3.0) * pixel(d) / 2)
    return out


def soft():
    rng = random.Random(5)
    out = []
    header(out, "Beads over a polished floor under an area light: soft, small shadows and reflections.",
           [1, 5, 8], [0, 0, 0], [0.04, 0.04, 0.06], [0.06, 0.06, 0.06])
    material(out, "floor", [0.7, 0.72, 0.8], 0.7, 0.25, 30)
    material(out, "bead", [0.2, 0.7, 0.4], 0.8, 0.2, 60)
    out.append("""[[lights]]
corner = [-1.0, 12, 1.0]
edge_u = [0.6, 0, 0]
edge_v = [0, 0, 0.6]
samples = [3, 3]
color = [0.75, 0.75, 0.7]
""")
    light(out, [12, 6, 2], [0.3, 0.3, 0.35])
    floor(out, "floor", 30)
    for k in range(200):
        x, z = rng.uniform(-4.0, 4.0), rng.uniform(-4.0, 3.0)
        y = rng.uniform(0.1, 6.0)
        d = math.dist((x, 0, z), (1, 5, 8))
        sphere(out, "bead", (x, y, z), rng.uniform(1.0, 3.0) * pixel(d) / 2)
    return out


for name, build in [("small-shadows", shadows), ("small-mirror", mirror), ("small-soft", soft)]:
    with open(f"scenes/{name}.toml", "w") as f:
        f.write("\n".join(build()))
