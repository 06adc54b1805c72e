#!/bin/bash
# Depth refinement's figures: the paper's Tables 1 and 2 measured on crescendo,
# the memory/overhead trade-off of reuse, and the time of a whole depth=1..5
# sequence against one conventional depth-5 render.
#
# Usage: bench/depth-refinement.sh [SCENEDIR]
#   SCENEDIR  holds the SPD scenes as NAME.nff or NAME.nff.gz (default: scenes/spd)
# Env:
#   PARTS      which parts to run, any of "table1 table2 reuse time" (default: all)
#   SCENES     scenes of the time part (default "balls gears mount rings teapot-s12")
#   REPS       quiet rounds of runs in the time part (a round: one conventional render, the
#              sequence, and the session as one and as two steps); medians are reported (default 11)
#   THREADS    threads (default 2)
#   CRESCENDO  the binary (default target/release/crescendo, built when missing)
#   WORK       scratch folder (default /tmp/depth-refinement)
# Needs: python3 (to read stats.json).
set -eu
case "${1:-}" in -h|--help) sed -n '2,/^set -eu/p' "$0" | sed '$d; s/^# \{0,1\}//' >&2; exit 2 ;; esac
root=$(cd "$(dirname "$0")/.." && pwd)
. "$root/bench/lib.sh"
SCENEDIR=$(cd "${1:-$root/scenes/spd}" && pwd)
cd "$root"
PARTS=${PARTS:-table1 table2 reuse time}
SCENES=${SCENES:-balls gears mount rings teapot-s12}
REPS=${REPS:-11}; THREADS=${THREADS:-2}; WORK=${WORK:-/tmp/depth-refinement}
CRESCENDO=${CRESCENDO:-target/release/crescendo}
[ -x "$CRESCENDO" ] || cargo build --release -q
mkdir -p "$WORK"
ONE_BY_ONE="depth=1; depth=2; depth=3; depth=4; depth=5"


steps() { # SCENE STEPS -> stats.json path
  local out="$WORK/run"; rm -rf "$out"
  "$CRESCENDO" render "$1" --threads "$THREADS" --steps "$2" --out-dir "$out" >/dev/null 2>&1
  echo "$out/stats.json"
}

py() { python3 - "$@"; }

if [[ " $PARTS " == *" table1 "* ]]; then
  echo "== Table 1: limit case (every ray hits, spawns a reflected and a transmitted ray), reuse=0"
  echo "   step: crescendo measured overhead / the paper's, for NS shadow rays per intersection"
  for ns in 2 6 20; do steps scenes/limit-case/ns$ns.toml "reuse=0 depth=1; depth=2; depth=3; depth=4; depth=5; depth=6" >/dev/null; cp "$WORK/run/stats.json" "$WORK/t1-$ns.json"; done
  py "$WORK" <<'PY'
import json, sys
w = sys.argv[1]
paper = {2: [0, 16.7, 25.0, 29.2, 31.2, 32.3], 6: [0, 7.1, 10.7, 12.5, 13.4, 13.8], 20: [0, 2.4, 3.6, 4.2, 4.5, 4.6]}
runs = {ns: json.load(open(f"{w}/t1-{ns}.json"))["steps"] for ns in (2, 6, 20)}
print("| step | NS=2 crescendo | NS=2 paper | NS=6 crescendo | NS=6 paper | NS=20 crescendo | NS=20 paper |")
print("|---|---|---|---|---|---|---|")
for k in range(6):
    name = "1" if k == 0 else f"{k} -> {k+1}"
    cells = []
    for ns in (2, 6, 20):
        cells += [f"{100 * runs[ns][k]['overhead_relative']:.2f}%", f"{paper[ns][k]:.2f}%"]
    print(f"| {name} | " + " | ".join(cells) + " |")
PY
fi

if [[ " $PARTS " == *" table2 "* ]]; then
  echo; echo "== Table 2: scenes/paper-27-lights.toml (27 point lights), reuse=0"
  f=$(steps scenes/paper-27-lights.toml "reuse=0 $ONE_BY_ONE")
  py "$f" <<'PY'
import json, sys
s = json.load(open(sys.argv[1]))["steps"]
paper = [0.0, 6.2, 10.8, 15.1, 15.6]
print("| step | re-traced | new rays (eye+refl+trans) | shadow | crescendo overhead | paper |")
print("|---|---|---|---|---|---|")
for k, st in enumerate(s):
    r = st["rays"]
    name = "1" if k == 0 else f"{k} -> {k+1}"
    print(f"| {name} | {r['retraced']} | {r['eye'] + r['reflected'] + r['transmitted']} | {r['shadow']} | {100 * st['overhead_relative']:.2f}% | {paper[k]:.1f}% |")
PY
fi

if [[ " $PARTS " == *" reuse "* ]]; then
  echo; echo "== Reuse: memory held against rays re-traced, sequence $ONE_BY_ONE"
  echo "| scene | reuse budget | most bytes held | re-traced rays | all rays | session bytes/point |"
  echo "|---|---|---|---|---|---|"
  for scene in "$(scene_file gears)" scenes/paper-27-lights.toml; do
    for budget in 0 256KiB 1MiB 4MiB 256MiB; do
      f=$(steps "$scene" "reuse=$budget $ONE_BY_ONE")
      py "$f" "$(basename "$scene")" "$budget" <<'PY'
import json, sys
s = json.load(open(sys.argv[1]))["steps"]
held = max(st["reuse_held_bytes"] for st in s)
retraced = sum(st["rays"]["retraced"] for st in s)
total = sum(sum(st["rays"][k] for k in ("eye", "reflected", "transmitted", "shadow", "retraced")) for st in s)
print(f"| {sys.argv[2]} | {sys.argv[3]} | {held} | {retraced} | {total} | {s[-1]['session_bytes_per_point']} |")
PY
    done
  done
fi

if [[ " $PARTS " == *" time "* ]]; then
  echo; echo "== Time: whole process, the sequence $ONE_BY_ONE (default reuse) vs one conventional depth-5 render"
  echo "   $THREADS threads, scene size. A round runs four processes, in an order that reverses every round:"
  echo "   the conventional render, the sequence, and, to show what each step adds, the session as one step"
  echo "   (depth=5) and as two (depth=1; depth=5). A round is kept only when other processes took under 5%"
  echo "   of the machine during each of its runs (/proc/stat); ratios are medians over the kept rounds of"
  echo "   each run's time over its round's conventional render; $REPS kept rounds;"
  echo "   $(nproc) cores, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | sed 's/^ //')"
  echo "| scene | conventional (s) | sequence (s) | ratio | ratio, quartiles | one step | two steps | each further step | rounds kept / run |"
  echo "|---|---|---|---|---|---|---|---|---|"
  for name in $SCENES; do
    py "$CRESCENDO" "$(scene_file "$name")" "$name" "$THREADS" "$REPS" "$WORK" "$ONE_BY_ONE" <<'PY'
import os, shutil, statistics, subprocess, sys, time
crescendo, scene, name, threads, reps, work, steps = sys.argv[1:]
reps = int(reps)
def session(s):
    return [crescendo, "render", scene, "--threads", threads, "--steps", s, "--out-dir", f"{work}/seq"]
runs = {
    "conventional": [crescendo, "render", scene, "--threads", threads, "--depth", "5", "-o", f"{work}/c.png"],
    "sequence": session(steps),
    "one": session("depth=5"),
    "two": session("depth=1; depth=5"),
}
tick = os.sysconf("SC_CLK_TCK")

def busy_seconds():
    # Every CPU's time spent busy so far, from /proc/stat.
    fields = [int(v) for v in open("/proc/stat").readline().split()[1:]]
    return (sum(fields[:8]) - fields[3] - fields[4]) / tick

def run(cmd):
    """Wall seconds of one run, and whether other processes took under 5% of the machine meanwhile."""
    shutil.rmtree(f"{work}/seq", ignore_errors=True)  # emptied outside the timed span
    busy = busy_seconds()
    start = time.perf_counter()
    child = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    _, status, usage = os.wait4(child.pid, 0)
    wall = time.perf_counter() - start
    if status != 0:
        sys.exit(f"depth-refinement: {' '.join(cmd)} failed")
    foreign = busy_seconds() - busy - usage.ru_utime - usage.ru_stime
    return wall, foreign < 0.05 * os.cpu_count() * wall

run(runs["conventional"])  # warm the page cache and the binary
rounds, kept = [], []
while len(kept) < reps and len(rounds) < 4 * reps:
    order = list(runs) if len(rounds) % 2 == 0 else list(runs)[::-1]
    timed = {k: run(runs[k]) for k in order}
    rounds.append({k: t[0] for k, t in timed.items()})
    if all(t[1] for t in timed.values()):
        kept.append(rounds[-1])
tried, note = len(rounds), ""
if len(kept) < reps:
    # The machine stayed busy: every round counts, and the row says so.
    kept, note = rounds, f" ({len(kept)} quiet: busy machine, all rounds used)"
def ratios(k):
    return sorted(r[k] / r["conventional"] for r in kept)
def median_ratio(k):
    return statistics.median(ratios(k))
q = statistics.quantiles(ratios("sequence"), n=4) if len(kept) > 1 else [ratios("sequence")[0]] * 3
# The sequence has three steps more than the two-step session.
further = (median_ratio("sequence") - median_ratio("two")) / 3
c = statistics.median(r["conventional"] for r in kept)
s = statistics.median(r["sequence"] for r in kept)
print(f"| {name} | {c:.3f} | {s:.3f} | {median_ratio('sequence'):.3f}x | {q[0]:.3f}-{q[2]:.3f} | "
      f"{median_ratio('one'):.3f}x | {median_ratio('two'):.3f}x | {100 * further:+.1f}% | {len(kept)} / {tried}{note} |")
PY
  done
fi
