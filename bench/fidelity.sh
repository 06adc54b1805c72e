#!/bin/bash
# How close crescendo's images are to POV-Ray 3.7 rendering the same NFF scenes
# under crescendo's own shading rules (nff2pov), beside the comparison with SPD's
# reference images: PSNR, mean FLIP and pixels off by more than OFF (of 255) in any
# channel, per scene.
#
# Usage: bench/fidelity.sh [SPDDIR]
#   SPDDIR  holds NAME.nff (or NAME.nff.gz) and, for the second comparison,
#           reference/NAME.png (default: ../shared/scenes/spd, relative to the
#           repository root)
# Env:
#   NFF2POV    the nff2pov.py converter (default: ../shared/bench/nff2pov/nff2pov.py)
#   SCENES     default: every SPD scene of the folder (balls, gears, jacks, lattice,
#              mount, nurbtst, rings, sample, shells, sombrero, teapot, teapot-s12,
#              tetra, tree and the size variants found there)
#   SIZE       width = height (default 512, SPD's reference size)
#   OFF        the "pixels off" threshold (default 8)
#   TARGET     mean FLIP each scene must stay within against POV-Ray (default 0.02);
#              the script exits 1 if any scene is above it
#   CRESCENDO  the binary (default target/release/crescendo, built when missing)
#   WORK       scratch folder (default /tmp/fidelity)
# Needs: povray (apt-get install -y povray), python3.
#
# Both renderers trace one ray through each pixel centre, depth 5, no weight cut-off;
# the teapots are rendered two-sided by crescendo (SPD's rule; POV-Ray's surfaces are
# all two-sided). What nff2pov cannot express is listed in its header.
set -eu
here=$(cd "$(dirname "$0")" && pwd)
. "$here/lib.sh"
at_most_one_argument "$@"
root=$(cd "$here/.." && pwd)
SPD=$(folder_arg "$root/../shared/scenes/spd" "${1:-}")
NFF2POV=${NFF2POV:-$root/../shared/bench/nff2pov/nff2pov.py}
[ -f "$NFF2POV" ] || { echo "fidelity: $NFF2POV not found; set NFF2POV" >&2; exit 2; }
SIZE=${SIZE:-512}; OFF=${OFF:-8}; TARGET=${TARGET:-0.02}
WORK=${WORK:-/tmp/fidelity}
CRESCENDO=${CRESCENDO:-$root/target/release/crescendo}
cd "$root"
[ -x "$CRESCENDO" ] || cargo build --release -q
command -v povray >/dev/null || { echo "fidelity: povray not found: apt-get install -y povray" >&2; exit 2; }
if [ -z "${SCENES:-}" ]; then
  SCENES=$(ls "$SPD" | sed -n 's/\.nff\(\.gz\)\{0,1\}$//p' | sort -u | tr '\n' ' ')
fi
mkdir -p "$WORK"

# A B -> "PSNR dB | FLIP | pixels off"
metric() {
  "$CRESCENDO" diff "$1" "$2" --off "$OFF" --json | python3 -c 'import json, sys
v = json.load(sys.stdin)
print("%.2f dB | %.4f | %d" % (float(v["psnr"]), v["flip"], v["off"]))'
}

echo "$SIZE x $SIZE, one ray per pixel centre, depth 5; pixels off: a channel differs by more than $OFF"
echo
echo "| scene | vs POV-Ray 3.7 (nff2pov): PSNR | mean FLIP | pixels off | vs SPD reference: PSNR | mean FLIP | pixels off |"
echo "|---|---|---|---|---|---|---|"
failed=""
for name in $SCENES; do
  nff="$SPD/$name.nff"
  if [ ! -f "$nff" ]; then
    [ -f "$nff.gz" ] || { echo "fidelity: no $nff(.gz)" >&2; exit 2; }
    gzip -dc "$nff.gz" > "$WORK/$name.nff"; nff="$WORK/$name.nff"
  fi
  flags=""; [ "${name#teapot}" != "$name" ] && flags="--two-sided"
  "$CRESCENDO" render "$nff" $flags --size "${SIZE}x$SIZE" -o "$WORK/$name-crescendo.png" 2>/dev/null
  python3 "$NFF2POV" "$nff" --size "${SIZE}x$SIZE" -o "$WORK/$name.pov"
  povray -D -GA +WT2 -A +FN File_Gamma=1.0 +W"$SIZE" +H"$SIZE" +I"$WORK/$name.pov" +O"$WORK/$name-pov.png" \
    >"$WORK/$name-pov.log" 2>&1 || { echo "fidelity: povray failed on $name, see $WORK/$name-pov.log" >&2; exit 1; }
  pov=$(metric "$WORK/$name-pov.png" "$WORK/$name-crescendo.png")
  ref="$SPD/reference/$name.png"
  if [ -f "$ref" ] && [ "$SIZE" = 512 ]; then spd=$(metric "$ref" "$WORK/$name-crescendo.png"); else spd="- | - | -"; fi
  echo "| $name | $pov | $spd |"
  flip=$(echo "$pov" | awk -F'|' '{gsub(/ /, "", $2); print $2}')
  awk -v f="$flip" -v t="$TARGET" 'BEGIN{exit !(f > t)}' && failed="$failed $name"
done
echo
echo "(images in $WORK; crescendo diff A.png B.png -o D.png shows where they differ)"
if [ -n "$failed" ]; then
  echo "fidelity: mean FLIP above $TARGET against POV-Ray:$failed" >&2
  exit 1
fi
echo "every scene within mean FLIP $TARGET of POV-Ray"
