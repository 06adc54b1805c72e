#!/bin/bash
# Whole-process wall time of `crescendo render` against POV-Ray 3.7 on the SPD scenes.
#
# Usage: bench/vs-povray.sh [SCENEDIR]
#   SCENEDIR  holds NAME.nff and pov/NAME.pov for every scene (the .pov files with their
#             '#version 3.7' lines); default: ../shared/scenes/spd, relative to the
#             repository root.
# Env:
#   SCENES     scenes to run (default: "balls gears mount rings teapot-s12 tetra tree
#              lattice shells")
#   REPS       runs per engine and scene, alternating crescendo, povray, crescendo, ...;
#              the median wall time is reported (default 3)
#   SIZE       image width = height (default 1024)
#   DEPTH      crescendo's --depth (default 5; POV-Ray's max_trace_level defaults to 5)
#   THREADS    threads for both engines (default 2)
#   CRESCENDO  the crescendo binary (default: target/release/crescendo, built with
#              `cargo build --release` when missing)
#   CRESCENDO_EXTRA  further flags for crescendo render (default none), e.g.
#              "--min-weight 0.0039" to prune rays as POV-Ray's adc_bailout (1/255) does
#   IDLE_WAIT  seconds to wait at most for an idle machine before each run (default 30;
#              0 to skip the wait)
#   WORK       where images and logs go (default: /tmp/vs-povray)
# Needs: povray (apt-get install -y povray), awk.
#
# Both engines: SIZE x SIZE, one ray per pixel centre, no antialiasing, THREADS threads,
# PNG written. crescendo: `render NAME.nff --size WxH --depth 5 --threads N -o x.png`.
# POV-Ray (flags as shared/bench/povray/run.sh): `povray -D -INAME.pov +WW +HH -A +WTN
# +FN -Oy.png File_Gamma=1.0`, run from the pov folder. POV-Ray has no command-line
# switch for max_trace_level; the .pov files do not set it, so its default, 5, applies.
# POV-Ray also prunes rays by adc_bailout (default 1/255), which crescendo does not
# (--min-weight 0).
set -eu

here=$(cd "$(dirname "$0")" && pwd)
. "$here/lib.sh"
at_most_one_argument "$@"

root=$(cd "$here/.." && pwd)
SCENEDIR=$(folder_arg "$root/../shared/scenes/spd" "${1:-}")
cd "$root"
SCENES=${SCENES:-balls gears mount rings teapot-s12 tetra tree lattice shells}
REPS=${REPS:-3}
SIZE=${SIZE:-1024}
DEPTH=${DEPTH:-5}
THREADS=${THREADS:-2}
IDLE_WAIT=${IDLE_WAIT:-30}
WORK=${WORK:-/tmp/vs-povray}
mkdir -p "$WORK"

command -v povray >/dev/null || { echo "vs-povray: povray not found: apt-get install -y povray" >&2; exit 1; }
CR=${CRESCENDO:-$root/target/release/crescendo}
CRESCENDO_EXTRA=${CRESCENDO_EXTRA:-}
if [ ! -x "$CR" ]; then
  echo "building $CR (cargo build --release)" >&2
  cargo build --release -p crescendo >&2
fi
[ -x "$CR" ] || { echo "vs-povray: $CR not found" >&2; exit 1; }
for name in $SCENES; do
  [ -f "$SCENEDIR/$name.nff" ] || { echo "vs-povray: $SCENEDIR/$name.nff not found" >&2; exit 1; }
  [ -f "$SCENEDIR/pov/$name.pov" ] || { echo "vs-povray: $SCENEDIR/pov/$name.pov not found" >&2; exit 1; }
done

median() { sort -g | awk '{a[NR]=$1} END{print (NR%2) ? a[(NR+1)/2] : (a[NR/2]+a[NR/2+1])/2}'; }
now() { date +%s.%N; }

printf 'machine:   %s cores, %s\n' "$(nproc)" "$(awk -F': ' '/^model name/{print $2; exit}' /proc/cpuinfo)"
printf 'povray:    %s\n' "$(povray --version 2>&1 | awk '/^POV-Ray/{print; exit}')"
printf 'crescendo: %s %s\n' "$CR" "$CRESCENDO_EXTRA"
printf '%sx%s, depth %s, 1 ray per pixel, no antialiasing, %s threads, median of %s alternating runs\n\n' \
  "$SIZE" "$SIZE" "$DEPTH" "$THREADS" "$REPS"

results=$WORK/results.txt
: > "$results"
printf '%-11s %12s %12s %9s\n' scene crescendo_s povray_s pov/cres
for name in $SCENES; do
  : > "$WORK/$name.cres"; : > "$WORK/$name.pov"
  for r in $(seq 1 "$REPS"); do
    wait_idle
    t0=$(now)
    # shellcheck disable=SC2086 # CRESCENDO_EXTRA is a list of flags
    "$CR" render "$SCENEDIR/$name.nff" --size "${SIZE}x$SIZE" --depth "$DEPTH" --threads "$THREADS" \
      $CRESCENDO_EXTRA -o "$WORK/$name-crescendo.png" > "$WORK/$name-crescendo.log" 2>&1 ||
      { echo "vs-povray: crescendo failed on $name, see $WORK/$name-crescendo.log" >&2; exit 1; }
    t1=$(now)
    awk -v a="$t0" -v b="$t1" 'BEGIN{printf "%.3f\n", b-a}' >> "$WORK/$name.cres"
    wait_idle
    t0=$(now)
    # From the pov folder, so relative file names in the scenes (sombrero's height field) resolve.
    (cd "$SCENEDIR/pov" && povray -D -I"$name.pov" +W"$SIZE" +H"$SIZE" -A +WT"$THREADS" +FN \
        -O"$WORK/$name-povray.png" File_Gamma=1.0) > "$WORK/$name-povray.log" 2>&1 ||
      { echo "vs-povray: povray failed on $name, see $WORK/$name-povray.log" >&2; exit 1; }
    t1=$(now)
    awk -v a="$t0" -v b="$t1" 'BEGIN{printf "%.3f\n", b-a}' >> "$WORK/$name.pov"
  done
  c=$(median < "$WORK/$name.cres"); p=$(median < "$WORK/$name.pov")
  echo "$name $c $p" >> "$results"
  awk -v n="$name" -v c="$c" -v p="$p" 'BEGIN{printf "%-11s %12.3f %12.3f %9.2f\n", n, c, p, p/c}'
done
awk '{ s += log($3 / $2); n++; if ($3 <= $2) slow = slow " " $1 }
     END { printf "%-11s %12s %12s %9.2f\n", "geomean", "", "", exp(s / n)
           printf "target (>= 5x geometric mean, faster on every scene): %s%s\n",
             (exp(s / n) >= 5 && slow == "") ? "met" : "NOT met",
             (slow == "") ? "" : "; not faster on:" slow }' "$results"
echo "(wall seconds of the whole process, parse and BVH build included; images and logs in $WORK)"
