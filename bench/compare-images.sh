#!/bin/bash
# How close crescendo's images are to SPD's reference images (POV-Ray 3.1) and to
# POV-Ray 3.7 renders of the same scenes: PSNR and mean FLIP from `crescendo diff`,
# and side-by-side pictures (reference | crescendo | difference x SCALE).
#
# Usage: bench/compare-images.sh [SPDDIR]
#   SPDDIR  holds NAME.nff, pov/NAME.pov and reference/NAME.png
#           (default: ../shared/scenes/spd, relative to the repository root)
# Env:
#   SCENES     default "balls gears mount rings teapot tetra tree"
#   MONTAGES   scenes whose side-by-side picture goes to docs/images (default "balls gears teapot")
#   SCALE      difference scale (default 4)
#   CRESCENDO  the binary (default target/release/crescendo, built when missing)
#   WORK       scratch folder (default /tmp/compare-images)
# Needs: povray (apt-get install -y povray).
set -eu
case "${1:-}" in -h|--help) sed -n '2,/^set -eu/p' "$0" | sed '$d; s/^# \{0,1\}//' >&2; exit 2 ;; esac
root=$(cd "$(dirname "$0")/.." && pwd)
SPD=$(cd "${1:-$root/../shared/scenes/spd}" && pwd)
cd "$root"
SCENES=${SCENES:-balls gears mount rings teapot tetra tree}
MONTAGES=${MONTAGES:-balls gears teapot}
SCALE=${SCALE:-4}; WORK=${WORK:-/tmp/compare-images}
CRESCENDO=${CRESCENDO:-target/release/crescendo}
[ -x "$CRESCENDO" ] || cargo build --release -q
command -v povray >/dev/null || { echo "compare-images: povray not found: apt-get install -y povray" >&2; exit 2; }
mkdir -p "$WORK" docs/images
metric() { # A B -> "PSNR dB / FLIP"
  "$CRESCENDO" diff "$1" "$2" --json | python3 -c 'import json, sys
v = json.load(sys.stdin)
print("%.2f dB / %.4f" % (float(v["psnr"]), v["flip"]))'
}
echo "| scene | crescendo vs SPD reference | POV-Ray 3.7 vs SPD reference | crescendo vs POV-Ray 3.7 |"
echo "|---|---|---|---|"
for name in $SCENES; do
  ref="$SPD/reference/$name.png"; [ -f "$ref" ] || { echo "no $ref" >&2; continue; }
  flags=""; [ "${name#teapot}" != "$name" ] && flags="--two-sided"
  "$CRESCENDO" render "$SPD/$name.nff" $flags -o "$WORK/$name-crescendo.png" 2>/dev/null
  (cd "$SPD/pov" && povray -D -I"$name.pov" +W512 +H512 -A +FN -O"$WORK/$name-pov37.png" File_Gamma=1.0) >"$WORK/$name-pov.log" 2>&1
  echo "| $name | $(metric "$ref" "$WORK/$name-crescendo.png") | $(metric "$ref" "$WORK/$name-pov37.png") | $(metric "$WORK/$name-pov37.png" "$WORK/$name-crescendo.png") |"
  case " $MONTAGES " in *" $name "*)
    "$CRESCENDO" diff "$ref" "$WORK/$name-crescendo.png" --scale "$SCALE" --montage "docs/images/compare-$name.png" >/dev/null ;;
  esac
done
echo "(PSNR / mean FLIP over 8-bit values; FLIP 0 is identical. Pictures: docs/images/compare-*.png)"
