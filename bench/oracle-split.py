#!/usr/bin/env python3
"""The oracle's split order: how few sample points the paper's reconstruction needs
for an image quality, when the cells to divide are chosen knowing the final image.

Usage: bench/oracle-split.py REFERENCE.png [--surfaces SURFACES.png] [--cell 16]
                             [--flip 0.05] [--at 0.20] [--every 0.01]
                             [--crescendo BIN] [--work DIR] [--json]

It rebuilds, from the conventional image REFERENCE.png (one ray per pixel centre),
what crescendo's width refinement would show with a given set of traced points: square
cells on a quadtree, root cells of --cell pixels, corners on the pixel-centre lattice,
pixels the bilinear interpolation of the corners of the cell that covers them, down to
one-pixel cells. Each corner takes the reference's colour (points past the right and
bottom edges take the nearest pixel's).

With --surfaces (what `crescendo surfaces` writes for the same scene and size), the
pixels are reconstructed by `reconstruct=edges` instead: in a cell whose corners met
different surfaces, each pixel blends only the corners on its own surface (their
bilinear weights renormalised; their mean where those weights are all zero), or,
where no corner is on it, the known points on it on the nearest square ring up to 8
pixels out, weighted by inverse squared distance; bilinear failing that. A pixel's
surface is read from the image, as the session's probes find it. `crescendo surfaces
--bounce` tells apart also the lights a hit sees and what its reflected and
transmitted rays meet: an image of those edges places shadows and reflections too.

Then it splits cells greedily by the true error:
always the cell whose reconstruction is furthest from the reference (L1, displayed
values) per new point a split costs. No estimate the session can make knows more.

Every --every of points fraction it writes the image and has `crescendo diff` measure
mean FLIP and PSNR against the reference. It prints those checkpoints, the first
fraction at which mean FLIP <= --flip, and FLIP at the fractions --at (comma-separated).
With --json, one object instead: {"checkpoints": [[fraction, flip, psnr, mixed], ...],
"first_at_flip": fraction or null, "mixed_at_flip": mixed or null, "flip_at": {fraction: flip}},
where mixed is the fraction of the pixels in leaves whose corners are on different
surfaces (null without --surfaces): what the session's probes would label, at most.

This is a bound on the split *order* only, for the same reconstruction: if the oracle
needs more than a target fraction, no priority can meet the target with these cells.
Greedy is not optimal, so it is a strong baseline, not a proof.

Needs: numpy and Pillow (Debian: python3-numpy python3-pil), and the crescendo binary.
"""
import argparse
import heapq
import json
import os
import subprocess
import sys

try:
    import numpy as np
    from PIL import Image
except ImportError:
    sys.exit("oracle-split: needs numpy and Pillow (apt-get install -y python3-numpy python3-pil)")


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("reference")
    ap.add_argument("--surfaces", help="`crescendo surfaces` image: reconstruct with placed edges")
    ap.add_argument("--cell", type=int, default=16, help="root cell size in pixels (power of two)")
    ap.add_argument("--flip", type=float, default=0.05, help="the mean FLIP to reach")
    ap.add_argument("--at", default="0.20", help="points fractions to report FLIP at, comma-separated")
    ap.add_argument("--every", type=float, default=0.01, help="points fraction between checkpoints")
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    ap.add_argument("--crescendo", default=os.path.join(root, "target/release/crescendo"))
    ap.add_argument("--work", default="/tmp/oracle-split")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    if args.cell < 1 or args.cell & (args.cell - 1):
        sys.exit(f"oracle-split: --cell must be a power of two, not {args.cell}")
    at = sorted(float(f) for f in args.at.split(","))
    os.makedirs(args.work, exist_ok=True)

    ref = np.asarray(Image.open(args.reference).convert("RGB"), dtype=np.float64) / 255.0
    height, width, _ = ref.shape
    labels = None
    if args.surfaces:
        rgb = np.asarray(Image.open(args.surfaces).convert("RGB"), dtype=np.int64)
        if rgb.shape != ref.shape:
            sys.exit(f"oracle-split: {args.surfaces} is not the size of {args.reference}")
        labels = (rgb[..., 0] << 16) | (rgb[..., 1] << 8) | rgb[..., 2]
    image = np.zeros_like(ref)
    known = set()
    # Known points at pixel centres, for the search around a pixel no corner matches.
    at_centre = np.zeros((height, width), dtype=bool)
    # Cells drawn with that search: their pixels depend on points outside them.
    searched = set()
    # The leaves whose corners are on different surfaces, and their pixels: those
    # the session's probes would have to label (at most; it probes along the edges).
    mixed = {}

    def colour(x, y):
        return ref[min(y, height - 1), min(x, width - 1)]

    def label(x, y):
        return labels[min(y, height - 1), min(x, width - 1)]

    def nearest_on_surface(i, j, at):
        for d in range(1, 9):
            total, acc = 0.0, np.zeros(3)
            ring = [(i + k, j - d) for k in range(-d, d + 1)] + [(i + k, j + d) for k in range(-d, d + 1)]
            ring += [(i - d, j + k) for k in range(-d + 1, d)] + [(i + d, j + k) for k in range(-d + 1, d)]
            for x, y in ring:
                if 0 <= x < width and 0 <= y < height and at_centre[y, x] and labels[y, x] == at:
                    w = 1.0 / ((x - i) ** 2 + (y - j) ** 2)
                    acc += ref[y, x] * w
                    total += w
            if total > 0:
                return acc / total
        return None

    def draw(x, y, s):
        """Reconstructs cell (x, y, s) into `image`; returns its L1 error."""
        c00, c10, c01, c11 = colour(x, y), colour(x + s, y), colour(x, y + s), colour(x + s, y + s)
        w, h = min(s, width - x), min(s, height - y)
        fx = (np.arange(w) / s)[None, :, None]
        fy = (np.arange(h) / s)[:, None, None]
        block = (c00 * (1 - fx) + c10 * fx) * (1 - fy) + (c01 * (1 - fx) + c11 * fx) * fy
        searched.discard((x, y, s))
        if labels is not None:
            corner_labels = np.array([label(x, y), label(x + s, y), label(x + s, y + s), label(x, y + s)])
            mixed.pop((x, y, s), None)
            if (corner_labels != corner_labels[0]).any():
                mixed[(x, y, s)] = w * h
                block = edges(x, y, s, w, h, fx[..., 0], fy[..., 0], block, corner_labels,
                              np.array([c00, c10, c11, c01]))
        image[y:y + h, x:x + w] = block
        return float(np.abs(block - ref[y:y + h, x:x + w]).sum())

    def edges(x, y, s, w, h, fx, fy, block, corner_labels, c):
        """A mixed cell by `reconstruct=edges` (crescendo_refine::edges::edge_value)."""
        at = labels[y:y + h, x:x + w]
        weights = np.stack([(1 - fx) * (1 - fy), fx * (1 - fy), fx * fy, (1 - fx) * fy], axis=-1)
        weights = np.broadcast_to(weights, (h, w, 4))
        mask = at[..., None] == corner_labels
        total = (weights * mask).sum(-1)
        n = mask.sum(-1)
        blended = ((weights * mask)[..., None] * c).sum(-2) / np.maximum(total, 1e-300)[..., None]
        mean = (mask[..., None] * c).sum(-2) / np.maximum(n, 1)[..., None]
        out = np.where((total > 0)[..., None], blended, np.where((n > 0)[..., None], mean, block))
        for j, i in zip(*np.nonzero(n == 0)):
            searched.add((x, y, s))
            found = nearest_on_surface(x + i, y + j, at[j, i])
            if found is not None:
                out[j, i] = found
        # The top-left corner is a sample point: its own colour.
        out[0, 0] = block[0, 0]
        return out

    def corners(x, y, s):
        return [(x, y), (x + s, y), (x, y + s), (x + s, y + s)]

    def new_points(x, y, s):
        h = s // 2
        return [p for p in [(x + h, y), (x, y + h), (x + h, y + h), (x + s, y + h), (x + h, y + s)] if p not in known]

    queue = []

    def offer(x, y, s):
        error = draw(x, y, s)
        if s > 1 and error > 0:
            heapq.heappush(queue, (-error / max(1, len(new_points(x, y, s))), x, y, s))

    s = args.cell
    def add(points):
        known.update(points)
        for x, y in points:
            if x < width and y < height:
                at_centre[y, x] = True

    for y in range(0, height, s):
        for x in range(0, width, s):
            add(corners(x, y, s))
    for y in range(0, height, s):
        for x in range(0, width, s):
            offer(x, y, s)

    pixels = width * height
    checkpoints = []

    def measure():
        # Pixels found by the search may have nearer points on their surface now.
        for cell in list(searched):
            draw(*cell)
        path = os.path.join(args.work, "oracle.png")
        Image.fromarray(np.clip(np.rint(image * 255), 0, 255).astype(np.uint8)).save(path)
        out = subprocess.run([args.crescendo, "diff", args.reference, path], capture_output=True, text=True)
        if out.returncode != 0:
            sys.exit(f"oracle-split: crescendo diff failed: {out.stderr.strip()}")
        words = out.stdout.split()
        flip, psnr = float(words[words.index("flip") + 1]), float(words[words.index("psnr") + 1])
        in_mixed = sum(mixed.values()) / pixels if labels is not None else None
        checkpoints.append((len(known) / pixels, flip, psnr, in_mixed))
        if not args.json:
            print(f"points {100 * checkpoints[-1][0]:5.1f}%  FLIP {flip:.4f}  PSNR {psnr:.2f} dB", flush=True)

    next_checkpoint = len(known) / pixels
    while queue:
        if len(known) / pixels >= next_checkpoint:
            measure()
            next_checkpoint += args.every
            if checkpoints[-1][1] <= args.flip and checkpoints[-1][0] >= max(at):
                break
        _, x, y, s = heapq.heappop(queue)
        searched.discard((x, y, s))
        mixed.pop((x, y, s), None)
        add(new_points(x, y, s))
        h = s // 2
        for cx, cy in [(x, y), (x + h, y), (x, y + h), (x + h, y + h)]:
            if cx < width and cy < height:
                offer(cx, cy, h)
    if not queue:
        measure()

    first = next((c for c in checkpoints if c[1] <= args.flip), None)

    def flip_at(fraction):
        # The last checkpoint at or below the fraction.
        below = [c[1] for c in checkpoints if c[0] <= fraction + 1e-9]
        return below[-1] if below else None

    if args.json:
        print(json.dumps({"checkpoints": checkpoints, "first_at_flip": first and first[0],
                          "mixed_at_flip": first and first[3],
                          "flip_at": {f"{f:.2f}": flip_at(f) for f in at}}))
    else:
        mixed_then = f", {100 * first[3]:.1f}% of the pixels in mixed leaves" if first and labels is not None else ""
        print(f"first at mean FLIP <= {args.flip}: " + (f"{100 * first[0]:.1f}% of the points{mixed_then}" if first else "never"))
        for f in at:
            print(f"mean FLIP at {100 * f:.0f}% of the points: {flip_at(f)}")


if __name__ == "__main__":
    main()
