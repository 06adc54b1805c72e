#!/bin/bash
# What checkpoints cost (issue 15's target: at most 1.03x with the default
# interval). Per scene and kind of render, the same render without and with
# `--checkpoint` (every EVERY seconds and at the end), alternately, REPS times
# each; prints the medians of the whole process's wall time, their ratio, the
# checkpoints written, the last one's size per sample point, the longest stall
# of the render to encode a periodic one (its file is written on a thread of its
# own), and how long the last one took to write and flush.
# Kinds:
#   plain   `render -o` at PLAIN_SIZE, depth 5
#   steps   `render --steps "$STEPS"` at STEPS_SIZE
#
# Usage: bench/checkpoint-cost.sh [SCENEDIR]
#   SCENEDIR  holds the scenes as NAME.nff, NAME.nff.gz or NAME.toml (default: scenes/spd)
# Env:
#   SCENES      scene names (default: "rings mount")
#   KINDS       any of "plain steps" (default: both)
#   PLAIN_SIZE  (default 6144x6144); STEPS_SIZE (default 3072x3072)
#   STEPS       (default "cell=16 depth=2; auto; depth=5")
#   EVERY       seconds between checkpoints (default 30, the default of --checkpoint-every)
#   REPS        runs of each (default 2)
#   THREADS     (default 2); IDLE_WAIT (default 30); WORK (default /tmp/checkpoint-cost)
# Needs: python3. Builds target/release/crescendo.
set -eu
root=$(cd "$(dirname "$0")/.." && pwd)
. "$root/bench/lib.sh"
at_most_one_argument "$@"
SCENEDIR=$(folder_arg "$root/scenes/spd" "${1:-}")
cd "$root"
SCENES=${SCENES:-rings mount}; KINDS=${KINDS:-plain steps}
PLAIN_SIZE=${PLAIN_SIZE:-6144x6144}; STEPS_SIZE=${STEPS_SIZE:-3072x3072}
STEPS=${STEPS:-cell=16 depth=2; auto; depth=5}
EVERY=${EVERY:-30}; REPS=${REPS:-2}; THREADS=${THREADS:-2}
IDLE_WAIT=${IDLE_WAIT:-30}; WORK=${WORK:-/tmp/checkpoint-cost}
cargo build --release -q
bin=$root/target/release/crescendo
mkdir -p "$WORK"


# Runs one render; prints its wall seconds. Its stderr goes to $WORK/last.err.
timed() {
  local start end
  start=$(date +%s.%N)
  "$bin" "$@" --threads "$THREADS" >/dev/null 2>"$WORK/last.err"
  end=$(date +%s.%N)
  python3 -c "print($end - $start)"
}

printf '%-8s %-6s %10s %10s %7s %6s %10s %9s %8s\n' scene kind without_s with_s ratio ckpts bytes/pt stall_ms last_ms
for name in $SCENES; do
  scene=$(scene_file "$name")
  for kind in $KINDS; do
    case $kind in
      plain) args=(render "$scene" --size "$PLAIN_SIZE" -o "$WORK/out.png") ;;
      steps) args=(render "$scene" --size "$STEPS_SIZE" --steps "$STEPS" --out-dir "$WORK/steps") ;;
      *) echo "${0##*/}: unknown kind $kind" >&2; exit 2 ;;
    esac
    without=(); with=()
    for _ in $(seq "$REPS"); do
      wait_idle; without+=("$(timed "${args[@]}")")
      rm -f "$WORK/c.ckpt"
      wait_idle; with+=("$(timed "${args[@]}" --checkpoint "$WORK/c.ckpt" --checkpoint-every "$EVERY")")
    done
    # The last run's checkpoints: how many, and the last one's size and stall.
    python3 - "$name" "$kind" "$WORK/last.err" "${without[*]}" "${with[*]}" "$("$bin" checkpoint "$WORK/c.ckpt" | sed -n 's/.*, \([0-9]*\) points traced/\1/p')" <<'EOF'
import re, statistics, sys
name, kind, err, without, with_, points = sys.argv[1:]
a = statistics.median(map(float, without.split()))
b = statistics.median(map(float, with_.split()))
lines = [l for l in open(err) if l.startswith("checkpoint: ")]
# The periodic ones stall the render while they are encoded; the last one is
# written straight from the session, and the process waits for it.
stalls = [int(m.group(1)) for l in lines[:-1] if (m := re.search(r"encoded in ([0-9]+) ms", l))]
m = re.search(r", ([0-9.]+) MB, written in ([0-9]+) ms", lines[-1])
per_point = float(m.group(1)) * 1e6 / int(points)
stall = str(max(stalls)) if stalls else "-"
print(f"{name:<8} {kind:<6} {a:10.2f} {b:10.2f} {b / a:6.3f}x {len(lines):6d} {per_point:10.1f} {stall:>9} {m.group(2):>8}")
EOF
  done
done
