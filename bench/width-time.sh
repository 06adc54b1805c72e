#!/bin/bash
# What width refinement and `auto` cost in time, against a conventional render of
# the same scene in the same run (issue 18's targets). Per scene:
#   cost     the session's own time for one step, least of ROUNDS rounds in one
#            process (crates/session/examples/step_cost.rs, parsing and the BVH left
#            out): `depth=5` (pixel mode, the conventional render), the cell step
#            that makes the same image (`cell=16 min-cell=1 tolerance=0 depth=5`),
#            the default cell step (`cell=16 depth=5`) and `auto` run to the end;
#            each as a ratio to `depth=5`, the default cell step also per ray.
#   flip     time to an image at mean FLIP <= 0.05 against the final one: `auto`
#            steps with budgets growing GROWTH percent a step from FIRST rays,
#            `--reference full`, the steps' elapsed time summed up to the first
#            one under 0.05; against the median `depth=5` render (REPS runs).
#   threads  `auto` to the end on 1 and on THREADS threads: the speed-up, CPU time
#            over wall time, the serial fraction that speed-up implies (Amdahl)
#            and what that fraction would allow on 16 cores.
#
# Usage: bench/width-time.sh [SCENEDIR]
#   SCENEDIR  holds the scenes as NAME.nff, NAME.nff.gz or NAME.toml (default: scenes/spd)
# Env:
#   SCENES   scene names (default: every scene in SCENEDIR)
#   PARTS    any of "cost flip threads" (default: all three)
#   SIZE     image size (default 1024x1024)
#   THREADS  threads (default 2)
#   ROUNDS   rounds of the cost and threads parts (default 5)
#   REPS     runs of the conventional render for the flip part (default 3)
#   FIRST    first auto budget in rays (default 10000); GROWTH percent (default 115)
#   IDLE_WAIT seconds to wait for an idle machine before each scene (default 30)
#   WORK     scratch folder (default /tmp/width-time)
# Needs: python3. Builds target/release/crescendo and the step_cost example.
set -eu
root=$(cd "$(dirname "$0")/.." && pwd)
. "$root/bench/lib.sh"
at_most_one_argument "$@"
SCENEDIR=$(folder_arg "$root/scenes/spd" "${1:-}")
cd "$root"
PARTS=${PARTS:-cost flip threads}; SIZE=${SIZE:-1024x1024}; THREADS=${THREADS:-2}
ROUNDS=${ROUNDS:-5}; REPS=${REPS:-3}; FIRST=${FIRST:-10000}; GROWTH=${GROWTH:-115}
IDLE_WAIT=${IDLE_WAIT:-30}; WORK=${WORK:-/tmp/width-time}
has() { [[ " $PARTS " == *" $1 "* ]]; }
cargo build --release -q && cargo build --release -q -p crescendo-session --example step_cost
CRESCENDO=target/release/crescendo; STEP_COST=target/release/examples/step_cost
mkdir -p "$WORK"
if [ -z "${SCENES:-}" ]; then
  SCENES=$(ls "$SCENEDIR" | sed -n 's/\.\(nff\.gz\|nff\|toml\)$//p' | sort -u | tr '\n' ' ')
fi
# Budgets whose totals grow by GROWTH percent a step, past any scene's rays, then the rest.
AUTO="auto,budget=$FIRST"; total=$FIRST
while [ "$total" -lt 200000000 ]; do
  next=$((total * GROWTH / 100)); AUTO="$AUTO; auto,budget=$((next - total))"; total=$next
done
AUTO="$AUTO; auto,budget=none"
COST_STEPS=("depth=5" "cell=16 min-cell=1 tolerance=0 depth=5" "cell=16 depth=5" "auto")

echo "$SIZE, $THREADS threads; $(nproc) cores, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | sed 's/^ //')"
for name in $SCENES; do
  f=$(scene_file "$name"); d=$WORK/$name; rm -rf "$d"; mkdir -p "$d"
  wait_idle
  if has cost; then
    SIZE=$SIZE THREADS=$THREADS "$STEP_COST" "$f" "$ROUNDS" "${COST_STEPS[@]}" >"$d/cost.txt"
    for k in 0 2; do  # the ray counts, for the per-ray ratio
      "$CRESCENDO" render "$f" --size "$SIZE" --threads "$THREADS" --steps "${COST_STEPS[$k]}" --out-dir "$d/rays-$k" >/dev/null 2>&1
    done
  fi
  if has flip; then
    for k in $(seq "$REPS"); do
      "$CRESCENDO" render "$f" --size "$SIZE" --threads "$THREADS" --steps "depth=5" --out-dir "$d/conventional-$k" >/dev/null 2>&1
    done
    "$CRESCENDO" render "$f" --size "$SIZE" --threads "$THREADS" --steps "$AUTO" --reference full --out-dir "$d/auto" >/dev/null 2>&1
  fi
  if has threads; then
    for t in 1 "$THREADS"; do
      /usr/bin/time -f "%e %U %S" -o "$d/time-$t.txt" env SIZE="$SIZE" THREADS=$t "$STEP_COST" "$f" "$ROUNDS" auto >"$d/threads-$t.txt"
    done
  fi
done

python3 - "$WORK" "$PARTS" "$THREADS" $SCENES <<'PY'
import glob, json, re, statistics, sys
work, parts, threads, names = sys.argv[1], sys.argv[2].split(), int(sys.argv[3]), sys.argv[4:]
KINDS = ("eye", "reflected", "transmitted", "shadow", "retraced")
rays = lambda path: sum(json.load(open(path))["steps"][0]["rays"][k] for k in KINDS)
least = lambda path: [float(m) for m in re.findall(r"least\s+([\d.]+)", open(path).read())]

if "cost" in parts:
    print("\nOne step, the session's own time (least of the rounds), and its ratio to `depth=5`:\n")
    print("| scene | `depth=5` ms | same image in cells | `cell=16 depth=5` | per ray | `auto` to the end |")
    print("|---|---|---|---|---|---|")
    for n in names:
        px, same, cell, auto = least(f"{work}/{n}/cost.txt")
        per_ray = (cell / rays(f"{work}/{n}/rays-2/stats.json")) / (px / rays(f"{work}/{n}/rays-0/stats.json"))
        print(f"| {n} | {px:.0f} | {same/px:.2f}x | {cell/px:.2f}x | {per_ray:.2f}x | {auto/px:.2f}x |")

if "flip" in parts:
    print("\nTime to mean FLIP <= 0.05 (auto, budgets growing a step), against one conventional render:\n")
    print("| scene | conventional ms | to FLIP 0.05 ms | ratio | points then | auto to the end ms |")
    print("|---|---|---|---|---|---|")
    for n in names:
        convs = [json.load(open(p))["steps"][0]["elapsed_ms"] for p in glob.glob(f"{work}/{n}/conventional-*/stats.json")]
        conv = statistics.median(convs)
        steps = json.load(open(f"{work}/{n}/auto/stats.json"))["steps"]
        ms, hit = 0.0, None
        for s in steps:
            ms += s["elapsed_ms"]
            if hit is None and s["flip"] <= 0.05:
                hit = (ms, s["points_fraction"])
        total = sum(s["elapsed_ms"] for s in steps)
        cell = f"{hit[0]:.0f} | {hit[0]/conv:.2f}x | {100*hit[1]:.1f}%" if hit else "not reached | | "
        print(f"| {n} | {conv:.0f} | {cell} | {total:.0f} |")

if "threads" in parts:
    print(f"\n`auto` to the end on 1 and {threads} threads (least of the rounds; CPU over wall for the whole process):\n")
    print(f"| scene | 1 thread ms | {threads} threads ms | speed-up | CPU / wall | serial fraction | speed-up on 16 cores |")
    print("|---|---|---|---|---|---|---|")
    for n in names:
        one, = least(f"{work}/{n}/threads-1.txt")
        many, = least(f"{work}/{n}/threads-{threads}.txt")
        wall, user, sys_ = map(float, open(f"{work}/{n}/time-{threads}.txt").read().split()[-3:])
        speed = one / many
        serial = min(max((threads / speed - 1) / (threads - 1), 0.0), 1.0) if threads > 1 else 1.0
        print(f"| {n} | {one:.0f} | {many:.0f} | {speed:.2f}x | {(user + sys_) / wall:.2f} | {100*serial:.0f}% | {1 / (serial + (1 - serial) / 16):.1f}x |")
PY
