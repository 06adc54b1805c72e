#!/bin/bash
# What tiling a frame costs (target: the tile processes over 2 cores, with
# plan and merge, at most 1.10x one whole-frame render). Per scene: one
# `render` of the whole frame on THREADS threads, then the farm's way on the
# same machine: `plan`, its tasks run PAR at a time, the next as one ends
# (`render --plan --tile`, TILE_THREADS threads each: the slots a farm's
# throttled array gives), and `merge`; REPS times each, alternately.
# Prints the medians of wall time, their ratio, that of their CPU time (user and
# system, children included), whether the merged frame is
# the whole render's bytes, and per task process the parse and BVH build time
# (from its stats.json): what a shared prebuilt scene cache would save.
#
# Usage: bench/farm.sh [SCENEDIR]
#   SCENEDIR  holds the scenes as NAME.nff, NAME.nff.gz or NAME.toml (default: scenes/spd)
# Env:
#   SCENES   scene names (default: "balls rings mount")
#   SIZE     (default 4096x4096); TILES (default: the plan's own choice for PAR slots);
#   STEPS    (default: none, a conventional render; given, the plan is made with --rects, which sessions need)
#   THREADS  (default 2); PAR (default 2); TILE_THREADS (default 1); REPS (default 1)
#   IDLE_WAIT (default 30); WORK (default /tmp/farm-bench)
#   BIN      the crescendo to time (default: target/release/crescendo, built)
# Needs: python3, xargs.
set -eu
root=$(cd "$(dirname "$0")/.." && pwd)
. "$root/bench/lib.sh"
at_most_one_argument "$@"
SCENEDIR=$(folder_arg "$root/scenes/spd" "${1:-}")
cd "$root"
SCENES=${SCENES:-balls rings mount}; SIZE=${SIZE:-4096x4096}; TILES=${TILES:-}; STEPS=${STEPS:-}
THREADS=${THREADS:-2}; PAR=${PAR:-2}; TILE_THREADS=${TILE_THREADS:-1}; REPS=${REPS:-1}
IDLE_WAIT=${IDLE_WAIT:-30}; WORK=${WORK:-/tmp/farm-bench}
if [ -z "${BIN:-}" ]; then cargo build --release -q; fi
bin=${BIN:-$root/target/release/crescendo}
mkdir -p "$WORK"


now() { date +%s.%N; }
# CPU seconds (user and system, children included) of the command, added to $WORK/cpu.
cpu() { /usr/bin/time -f "%U %S" -a -o "$WORK/cpu" "$@"; }
cpu_sum() { python3 -c "print(sum(float(x) for l in open('$WORK/cpu') for x in l.split()))"; }
steps=(); rects=(); [ -n "$STEPS" ] && steps=(--steps "$STEPS") && rects=(--rects)
tiles=(); [ -n "$TILES" ] && tiles=(--tiles "$TILES")

printf '%-8s %6s %9s %9s %9s %9s %9s %7s %7s %9s %10s %10s\n' \
  scene tiles one_s plan_s tiles_s merge_s farm_s ratio cpu identical parse_ms build_ms
for name in $SCENES; do
  scene=$(scene_file "$name")
  ones=(); plans=(); tiless=(); merges=(); one_cpus=(); farm_cpus=()
  for _ in $(seq "$REPS"); do
    wait_idle
    : > "$WORK/cpu"
    t0=$(now)
    if [ -n "$STEPS" ]; then
      cpu "$bin" render "$scene" --size "$SIZE" --threads "$THREADS" "${steps[@]}" --out-dir "$WORK/one" >/dev/null 2>&1
      one=$(ls "$WORK"/one/step-*.png | grep -v points | sort | tail -1)
    else
      cpu "$bin" render "$scene" --size "$SIZE" --threads "$THREADS" -o "$WORK/one.png" >/dev/null 2>&1
      one=$WORK/one.png
    fi
    ones+=("$(python3 -c "print($(now) - $t0)")")
    one_cpus+=("$(cpu_sum)")
    wait_idle
    rm -rf "$WORK/plan"
    : > "$WORK/cpu"
    t0=$(now)
    cpu "$bin" plan "$scene" --size "$SIZE" "${tiles[@]}" "${rects[@]}" --slots "$PAR" --threads "$THREADS" --out-dir "$WORK/plan" >/dev/null 2>&1
    t1=$(now)
    n=$(python3 -c "import json; print(len(json.load(open('$WORK/plan/plan.json'))['tiles']))")
    seq 0 $((n - 1)) | cpu xargs -P "$PAR" -I{} "$bin" render --plan "$WORK/plan" --tile {} \
      --threads "$TILE_THREADS" "${steps[@]}" >/dev/null 2>&1
    t2=$(now)
    cpu "$bin" merge "$WORK/plan" -o "$WORK/merged.png" 2>/dev/null
    t3=$(now)
    farm_cpus+=("$(cpu_sum)")
    plans+=("$(python3 -c "print($t1 - $t0)")"); tiless+=("$(python3 -c "print($t2 - $t1)")")
    merges+=("$(python3 -c "print($t3 - $t2)")")
  done
  identical=no; cmp -s "$WORK/merged.png" "$one" && identical=yes
  python3 - "$name" "$WORK/plan" "$identical" "${ones[*]}" "${plans[*]}" "${tiless[*]}" "${merges[*]}" \
    "${one_cpus[*]}" "${farm_cpus[*]}" <<'PY'
import glob, json, statistics, sys
name, plan, identical, *runs = sys.argv[1:]
one, p, t, m, one_cpu, farm_cpu = (statistics.median(map(float, r.split())) for r in runs)
stats = [json.load(open(f)) for f in sorted(glob.glob(f"{plan}/tiles/*.json"))]
parse = statistics.mean(s["parse_ms"] for s in stats)
build = statistics.mean(s["build_ms"] for s in stats)
farm = p + t + m
print(f"{name:<8} {len(stats):6d} {one:9.2f} {p:9.2f} {t:9.2f} {m:9.2f} {farm:9.2f} {farm / one:6.3f}x {farm_cpu / one_cpu:6.3f}x {identical:>9} {parse:10.1f} {build:10.1f}")
PY
done
