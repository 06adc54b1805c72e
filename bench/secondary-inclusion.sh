#!/bin/bash
# What the secondary inclusion test finds and what it costs: one fixed cell step
# (`depth=5 cell=16`) with `inclusion=eye` (the paper's test of the eye rays) and
# `inclusion=all` (also the shadow and reflected rays of covered cells), against
# the conventional render: the points traced, the pixels more than 0.1 (of 1) off in
# some channel, mean FLIP, the secondary test's splits and the step's time.
#
# Usage: bench/secondary-inclusion.sh [SCENEDIR]
#   SCENEDIR  holds the scenes as NAME.nff, NAME.nff.gz or NAME.toml (default: scenes)
# Env:
#   SCENES     scene names (default "small-shadows small-mirror small-soft small-objects")
#   SIZE       image size (default 512x512)
#   THREADS    threads (default 2)
#   PICTURES   scenes whose points and difference images go to OUT (default none)
#   OUT        where the pictures go (default docs/images)
#   CRESCENDO  the binary (default target/release/crescendo, built when missing)
#   WORK       scratch folder (default /tmp/secondary-inclusion)
set -eu
case "${1:-}" in -h|--help) sed -n '2,/^set -eu/p' "$0" | sed '$d; s/^# \{0,1\}//' >&2; exit 2 ;; esac
root=$(cd "$(dirname "$0")/.." && pwd)
. "$root/bench/lib.sh"
SCENEDIR=$(folder_arg "$root/scenes" "${1:-}")
cd "$root"
SCENES=${SCENES:-small-shadows small-mirror small-soft small-objects}
SIZE=${SIZE:-512x512}; THREADS=${THREADS:-2}; PICTURES=${PICTURES:-}; OUT=${OUT:-docs/images}
WORK=${WORK:-/tmp/secondary-inclusion}
CRESCENDO=${CRESCENDO:-target/release/crescendo}
[ -x "$CRESCENDO" ] || cargo build --release -q
mkdir -p "$WORK"

echo "$SIZE, $THREADS threads; $(nproc) cores, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | sed 's/^ //')"
printf '| %s | %s | %s | %s | %s | %s | %s | %s | %s |\n' scene "points, eye" "points, all" ratio \
  "off > 0.1, eye" "off > 0.1, all" "FLIP eye / all" "secondary splits" "ms eye / all"
echo '|---|---|---|---|---|---|---|---|---|'
for name in $SCENES; do
  f=$(scene_file "$name")
  "$CRESCENDO" render "$f" --size "$SIZE" --threads "$THREADS" -o "$WORK/$name-conventional.png" >/dev/null 2>&1
  for inclusion in eye all; do
    dir=$WORK/$name-$inclusion
    rm -rf "$dir"
    "$CRESCENDO" render "$f" --size "$SIZE" --threads "$THREADS" --points \
      --steps "depth=5 cell=16 inclusion=$inclusion" --out-dir "$dir" >/dev/null 2>&1
    "$CRESCENDO" diff "$WORK/$name-conventional.png" "$dir/step-01.png" --off 25 --json >"$dir/diff.json"
    if [[ " $PICTURES " == *" $name "* ]]; then
      mkdir -p "$OUT"
      cp "$dir/step-01-points.png" "$OUT/secondary-$name-points-$inclusion.png"
      "$CRESCENDO" diff "$WORK/$name-conventional.png" "$dir/step-01.png" --scale 4 \
        -o "$OUT/secondary-$name-difference-$inclusion.png" >/dev/null
    fi
  done
  python3 - "$WORK" "$name" <<'PY'
import json, sys
work, name = sys.argv[1:]
def get(inclusion):
    step = json.load(open(f"{work}/{name}-{inclusion}/stats.json"))["steps"][0]
    diff = json.load(open(f"{work}/{name}-{inclusion}/diff.json"))
    pixels = step["points_traced"] / step["points_fraction"]
    return step, diff, pixels
(e, de, px), (a, da, _) = get("eye"), get("all")
pct = lambda x: f"{100 * x:.2f}%"
print(f"| {name} | {pct(e['points_fraction'])} | {pct(a['points_fraction'])} | "
      f"{a['points_fraction'] / e['points_fraction']:.2f}x | {pct(de['off'] / px)} | {pct(da['off'] / px)} | "
      f"{de['flip']:.4f} / {da['flip']:.4f} | {a['secondary_splits']} | {e['elapsed_ms']:.0f} / {a['elapsed_ms']:.0f} |")
PY
done
