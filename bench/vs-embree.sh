#!/bin/bash
# crescendo's ray kernel against Intel Embree 3 on the same meshes, camera and rays.
#
# Usage: bench/vs-embree.sh [MESHDIR]
#   MESHDIR   holds teapot-s12.obj.gz and tetra.obj.gz (or the plain .obj files);
#             default: scenes/spd/obj of this repository.
# Env:
#   EMBREE_BENCH_SRC  embree-bench's sources (default: ../shared/bench/embree-bench,
#                     relative to the repository root); built into $WORK if needed.
#   CRESCENDO         the crescendo binary (default: target/release/crescendo,
#                     built with `cargo build --release` when missing).
#   MESHES            meshes to run (default: "teapot-s12 tetra").
#   THREADS           thread counts (default: "1 2").
#   SIZE              image size (default: 1024x1024).
#   REPS              repetitions inside each run; each engine prints the median (default 5).
#   ROUNDS            runs per engine, alternating embree, crescendo, embree, ...; the
#                     median over rounds is reported (default 3).
#   IDLE_WAIT         seconds to wait at most for an idle machine before each run (default 30;
#                     0 to skip the wait).
#   WORK              scratch folder (default: /tmp/vs-embree).
# Needs: libembree-dev (apt-get install -y libembree-dev), a C compiler, gzip, awk.
#
# Every mode of embree-bench is matched by one of `crescendo bench-rays`:
#   primary_1 / primary_1t, shadow_1 / shadow_1t, secondary_1 / secondary_1t (1 thread),
#   primary_16 / primary_packets_1t (packets of 4x4 pixels; crescendo's packets take four
#   such blocks side by side), primary_16_mt / primary_packets_nt,
#   primary_1_mt / primary_nt, shadow_1_mt / shadow_nt, secondary_1_mt / secondary_nt.
# crescendo's shadow_packets_1t and secondary_packets_1t (its coherent path on the same
# rays) are set against Embree's single rays, which is all embree-bench has for them.
# Meshes beyond SPD's: `python3 ../shared/bench/embree-bench/make_meshes.py DIR [2000000]`
# writes icosphere.obj, soup.obj (and soup-2000000.obj); then
# `MESHES="icosphere soup soup-2000000" bench/vs-embree.sh DIR`.
# Both use embree-bench's default camera (bounds centre + (0, 0, 2.5 radius), 45 degrees).
set -eu

here=$(cd "$(dirname "$0")" && pwd)
. "$here/lib.sh"
at_most_one_argument "$@"

root=$(cd "$here/.." && pwd)
MESHDIR=$(folder_arg "$root/scenes/spd/obj" "${1:-}")
cd "$root"
SRC=${EMBREE_BENCH_SRC:-../shared/bench/embree-bench}
MESHES=${MESHES:-teapot-s12 tetra}
THREADS=${THREADS:-1 2}
SIZE=${SIZE:-1024x1024}
REPS=${REPS:-5}
ROUNDS=${ROUNDS:-3}
IDLE_WAIT=${IDLE_WAIT:-30}
WORK=${WORK:-/tmp/vs-embree}
mkdir -p "$WORK"

# --- embree-bench, built outside the repository ------------------------------------
[ -f "$SRC/embree-bench.c" ] || { echo "vs-embree: $SRC/embree-bench.c not found (set EMBREE_BENCH_SRC)" >&2; exit 1; }
[ -f /usr/include/embree3/rtcore.h ] || { echo "vs-embree: Embree 3 headers missing: apt-get install -y libembree-dev" >&2; exit 1; }
EB=$WORK/embree-bench
if [ ! -x "$EB" ] || [ "$SRC/embree-bench.c" -nt "$EB" ]; then
  echo "building $EB from $SRC/embree-bench.c" >&2
  ${CC:-cc} -O2 -Wall -Wextra -o "$EB" "$SRC/embree-bench.c" -lembree3 -lpthread -lm
fi

# --- crescendo ------------------------------------------------------------------------
CR=${CRESCENDO:-$root/target/release/crescendo}
if [ ! -x "$CR" ]; then
  echo "building $CR (cargo build --release)" >&2
  cargo build --release -p crescendo >&2
fi
[ -x "$CR" ] || { echo "vs-embree: $CR not found" >&2; exit 1; }

# --- helpers --------------------------------------------------------------------------
median() { sort -g | awk '{a[NR]=$1} END{if (NR==0) print "nan"; else print a[int((NR+1)/2)]}'; }
eb_field() { # mode, field (rate|hits), log
  awk -v m="$1" -v f="$2" '$1==m { if (f=="rate") print $2; else for (i=3;i<=NF;i++) if ($i ~ "^"f"=") { sub("^"f"=", "", $i); print $i } }' "$3"
}
cr_field() { # key, json
  sed -n "s/.*\"$1\":\([-0-9.eE+]*\).*/\1/p" "$2"
}

printf 'machine: %s cores, %s\n' "$(nproc)" "$(awk -F': ' '/^model name/{print $2; exit}' /proc/cpuinfo)"
printf 'embree:  %s (%s)\n' "$EB" "$(dpkg-query -W -f '${Version}' libembree3-3 2>/dev/null || echo '?')"
printf 'crescendo: %s\n' "$CR"
printf 'size %s, reps %s per run, median of %s alternating rounds\n\n' "$SIZE" "$REPS" "$ROUNDS"

rows=$WORK/rows.txt; hits=$WORK/hits.txt
: > "$rows"; : > "$hits"
for mesh in $MESHES; do
  if [ -f "$MESHDIR/$mesh.obj.gz" ]; then
    obj=$WORK/$mesh.obj; gz=$MESHDIR/$mesh.obj.gz
    [ "$obj" -nt "$gz" ] || gunzip -c "$gz" > "$obj"
    cobj=$gz
  elif [ -f "$MESHDIR/$mesh.obj" ]; then
    obj=$MESHDIR/$mesh.obj; cobj=$obj
  else
    echo "vs-embree: $MESHDIR/$mesh.obj.gz not found" >&2; exit 1
  fi
  for t in $THREADS; do
    for r in $(seq 1 "$ROUNDS"); do
      wait_idle
      log=$WORK/$mesh-t$t-r$r.embree
      # embree-bench exits 3 when a check fails; its primary_16 packets may differ from
      # the single rays on a few pixels. The modes compared here are checked below.
      "$EB" --threads "$t" --reps "$REPS" --res "$SIZE" "$obj" > "$log" || [ $? -eq 3 ]
      wait_idle
      json=$WORK/$mesh-t$t-r$r.json
      "$CR" bench-rays "$cobj" --threads "$t" --reps "$REPS" --size "$SIZE" --json > "$json"
    done
    for pair in primary_1:primary_1t shadow_1:shadow_1t secondary_1:secondary_1t \
                primary_16:primary_packets_1t shadow_1:shadow_packets_1t secondary_1:secondary_packets_1t \
                primary_16_mt:primary_packets_nt \
                primary_1_mt:primary_nt shadow_1_mt:shadow_nt secondary_1_mt:secondary_nt; do
      em=${pair%%:*}; cm=${pair#*:}
      e=$(for r in $(seq 1 "$ROUNDS"); do eb_field "$em" rate "$WORK/$mesh-t$t-r$r.embree"; done | median)
      c=$(for r in $(seq 1 "$ROUNDS"); do cr_field "$cm" "$WORK/$mesh-t$t-r$r.json"; done | median)
      case $em in *_mt) mt=$t ;; *) mt=1 ;; esac
      [ "$t" = 1 ] || [ "$mt" != 1 ] || continue # the 1-thread modes come from the t=1 runs
      echo "$mesh $mt $em $cm $e $c" >> "$rows"
    done
    l=$WORK/$mesh-t$t-r1.embree; j=$WORK/$mesh-t$t-r1.json
    echo "$mesh $t $(awk '$1=="mesh"{for(i=2;i<=NF;i++) if ($i ~ /^triangles=/) {sub("triangles=","",$i); print $i}}' "$l") \
      $(eb_field primary_1 hits "$l") $(cr_field primary_hits "$j") \
      $(eb_field secondary_1 hits "$l") $(cr_field secondary_hits "$j") \
      $(eb_field shadow_1 hits "$l") $(cr_field shadow_occluded "$j") \
      $(eb_field primary_1_mt mismatch "$l") $(cr_field mismatch "$j")" >> "$hits"
  done
done

printf '%-13s %3s %-15s %-20s %10s %10s %7s\n' mesh thr embree-mode crescendo-mode embree crescendo ratio
awk '{ printf "%-13s %3s %-15s %-20s %10.3f %10.3f %7.3f\n", $1, $2, $3, $4, $5, $6, ($5 > 0 ? $6 / $5 : 0) }' "$rows"
echo "(Mrays/s; ratio = crescendo / embree; targets: the single-ray modes (_1t) >= 1.0, primary_packets_1t >= primary_16)"
echo
printf '%-11s %3s %9s %17s %17s %17s %9s\n' mesh thr triangles 'primary hits' 'secondary hits' 'shadow occluded' mismatch
printf '%-11s %3s %9s %17s %17s %17s %9s\n' '' '' '' 'embree/crescendo' 'embree/crescendo' 'embree/crescendo' 'e/c'
awk '{ printf "%-11s %3s %9s %17s %17s %17s %9s\n", $1, $2, $3, $4"/"$5, $6"/"$7, $8"/"$9, $10"/"$11 }' "$hits"
echo "(primary rays are the same rays: their hits may differ only where a ray grazes an edge"
echo " shared by two triangles, which the two kernels settle differently, at most 1 in 10^5 rays;"
echo " secondary and shadow rays start from each engine's own hit points and normals, so a few"
echo " rays in 10^5 may differ in the last bits and flip)"
awk -v rays="$SIZE" 'BEGIN { split(rays, wh, "x"); n = wh[1] * wh[2] }
  { d = $4 - $5; if (d < 0) d = -d; if (d > n * 1e-5) bad = 1 }
  END { if (bad) { print "vs-embree: primary hit counts differ by more than 1 in 10^5 rays" > "/dev/stderr"; exit 1 } }' "$hits"
awk '$4 ~ /^(primary|shadow|secondary)_1t$|^primary_packets_1t$/ && $5 > 0 && $6 / $5 < 1.0 { printf "below target: %s %s %.3f\n", $1, $4, $6 / $5; n++ } END { if (!n) print "targets met: every single-ray mode and primary_packets_1t >= 1.0 x embree" }' "$rows"
