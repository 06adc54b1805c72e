#!/bin/bash
# Whether two builds of crescendo make the same images and count the same rays: for
# a restructuring that must not change behaviour. Each scene is rendered
# conventionally and through six step sequences (pixel mode, cell mode, auto, tight
# reuse budgets, a region) by both binaries; every PNG must be byte-identical, and
# every step's ray counts, cells and splits equal. Timings, the bytes that kept rays
# hold (vector capacities) and an auto step's finished-point count are not compared.
#
# Usage: bench/same-output.sh BASE NEW [SCENEDIR]
#   BASE, NEW  two crescendo binaries (e.g. a copy of target/release/crescendo made
#              before the change, and the one after)
#   SCENEDIR   NAME.nff or NAME.nff.gz scenes (default: scenes/spd)
# Env:
#   SIZE     image size (default 160x120)
#   THREADS  threads (default 2)
#   KINDS    which sequences: any of "pixel cells" (default both; the conventional
#            render always): after a change to what cell mode decides, "pixel"
#            checks that the rest is unchanged
#   WORK     scratch folder (default /tmp/same-output)
# Needs: python3. Exits 1 when anything differs, listing it.
set -eu
root=$(cd "$(dirname "$0")/.." && pwd)
. "$root/bench/lib.sh"
case "${1:-}" in -h|--help) usage ;; esac
[ $# -ge 2 ] && [ $# -le 3 ] || usage
BASE=$(realpath "$1"); NEW=$(realpath "$2")
SCENEDIR=$(folder_arg "$root/scenes/spd" "${3:-}")
SIZE=${SIZE:-160x120}; THREADS=${THREADS:-2}; WORK=${WORK:-/tmp/same-output}
KINDS=${KINDS:-pixel cells}
SEQUENCES=()
if [[ " $KINDS " == *" pixel "* ]]; then
  SEQUENCES+=("depth=1; depth=3, reuse=0; depth=5; depth=2" "depth=1 reuse=64KiB; depth=4; depth=5")
fi
if [[ " $KINDS " == *" cells "* ]]; then
  SEQUENCES+=(
    "cell=16 tolerance=0.05 depth=1; min-cell=1/2 depth=5; depth=3"
    "auto,budget=100k; auto,budget=300k; auto"
    "cell=8 min-cell=1 tolerance=0 depth=2 reuse=100KiB; depth=4"
    "depth=2; cell=16 tolerance=0.02 region=10,10,100,90; auto,budget=50k,depth=4; region=all min-cell=1/2"
  )
fi
rm -rf "$WORK"; mkdir -p "$WORK"
differ=0
for scene in "$SCENEDIR"/*.nff "$SCENEDIR"/*.nff.gz; do
  [ -f "$scene" ] || continue
  name=$(basename "$scene"); name=${name%.gz}; name=${name%.nff}
  flags=(--size "$SIZE" --threads "$THREADS")
  case $name in teapot*) flags+=(--two-sided) ;; esac
  for which in base new; do
    bin=$BASE; [ $which = new ] && bin=$NEW
    "$bin" render "$scene" "${flags[@]}" -o "$WORK/$which-$name.png" >/dev/null 2>&1
    for k in "${!SEQUENCES[@]}"; do
      "$bin" render "$scene" "${flags[@]}" --steps "${SEQUENCES[$k]}" --out-dir "$WORK/$which-$name-$k" >/dev/null 2>&1
    done
  done
  cmp -s "$WORK/base-$name.png" "$WORK/new-$name.png" || { echo "$name: the conventional images differ"; differ=1; }
  for k in "${!SEQUENCES[@]}"; do
    b="$WORK/base-$name-$k" n="$WORK/new-$name-$k"
    for png in "$b"/step-*.png; do
      cmp -s "$png" "$n/$(basename "$png")" || { echo "$name, \"${SEQUENCES[$k]}\": $(basename "$png") differs"; differ=1; }
    done
    python3 - "$b/stats.json" "$n/stats.json" "$name, \"${SEQUENCES[$k]}\"" <<'EOF' || differ=1
import json, sys
keys = ["rays", "points_traced", "cells", "cells_split", "inclusion_splits", "inclusion_tests", "candidate_eye_rays", "auto"]
a, b = (json.load(open(p))["steps"] for p in sys.argv[1:3])
# Rays of a kind one build counts and the other does not (0) are no difference.
def value(step, key):
    v = step.get(key)
    return {k: n for k, n in v.items() if n} if key == "rays" else v
bad = [f"step {x['index']}: {k}" for x, y in zip(a, b) for k in keys if value(x, k) != value(y, k)]
if len(a) != len(b) or bad:
    print(f"{sys.argv[3]}: " + ", ".join(bad or ["a different number of steps"]))
    sys.exit(1)
EOF
  done
done
[ $differ = 0 ] && echo "same images and ray counts"
exit $differ
