#!/bin/bash
# What checkpoints cost (target: at most 1.03x with the default interval). Per
# scene and kind of render, the same render without and with `--checkpoint`
# (every EVERY seconds; a completed render removes it), alternately, REPS times
# each; with KEEP=1 a third run each time, with `--keep-checkpoint` (a last
# whole snapshot at the end). Prints the medians of the whole process's wall
# time and of its CPU time, their ratios, the periodic checkpoints written, their size per sample
# point, the share of the state they wrote (a session's journal appends what changed; a
# plain render's journal appends rows), the processor time a writer took on average, the longest the render stopped for one (the moment a snapshot of the
# process takes: a copy of it writes the file), the peak memory with and
# without, and with KEEP=1 how long the last one took.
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
#   REPS        runs of each (default 2); KEEP (default 0)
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
EVERY=${EVERY:-30}; REPS=${REPS:-2}; KEEP=${KEEP:-0}; THREADS=${THREADS:-2}
IDLE_WAIT=${IDLE_WAIT:-30}; WORK=${WORK:-/tmp/checkpoint-cost}
cargo build --release -q
bin=$root/target/release/crescendo
mkdir -p "$WORK"


# Runs one render; prints its wall seconds, its CPU seconds (user and system,
# which a machine shared with other work disturbs less; a checkpoint's writer
# process included) and its peak memory in MB. Its stderr goes to $WORK/last.err.
timed() {
  /usr/bin/time -f "%e,%U,%S,%M" -o "$WORK/last.time" "$bin" "$@" --threads "$THREADS" >/dev/null 2>"$WORK/last.err"
  python3 -c "w, u, s, m = map(float, open('$WORK/last.time').read().split(',')); print(f'{w}:{u + s}:{m / 1e3:.0f}')"
}

printf '%-8s %-6s %10s %10s %7s %7s %10s %7s %7s %6s %9s %8s %9s %9s %8s %8s %8s\n' \
  scene kind without_s with_s ratio cpu kept_s ratio cpu ckpts bytes/pt written stall_ms writer_ms last_ms mb mb_with
for name in $SCENES; do
  scene=$(scene_file "$name")
  for kind in $KINDS; do
    case $kind in
      plain) args=(render "$scene" --size "$PLAIN_SIZE" -o "$WORK/out.png") ;;
      steps) args=(render "$scene" --size "$STEPS_SIZE" --steps "$STEPS" --out-dir "$WORK/steps") ;;
      *) echo "${0##*/}: unknown kind $kind" >&2; exit 2 ;;
    esac
    ckpt=(--checkpoint "$WORK/c.ckpt" --checkpoint-every "$EVERY")
    without=(); with=(); kept=()
    for _ in $(seq "$REPS"); do
      wait_idle; without+=("$(timed "${args[@]}")")
      rm -f "$WORK/c.ckpt"
      wait_idle; with+=("$(timed "${args[@]}" "${ckpt[@]}")")
      cp "$WORK/last.err" "$WORK/with.err"
      if [ "$KEEP" = 1 ]; then
        rm -f "$WORK/c.ckpt"
        wait_idle; kept+=("$(timed "${args[@]}" "${ckpt[@]}" --keep-checkpoint)")
      fi
    done
    # The last run's checkpoints: how many, their size and stall; the kept one's write.
    python3 - "$name" "$kind" "$WORK/with.err" "$WORK/last.err" "${without[*]}" "${with[*]}" "${kept[*]:-}" <<'EOF'
import re, statistics, sys
name, kind, with_err, kept_err, without, with_, kept = sys.argv[1:]
# Each run is WALL:CPU:MB; the medians of each, and their ratios.
def medians(runs):
    runs = [tuple(map(float, r.split(":"))) for r in runs.split()]
    return tuple(statistics.median(r[k] for r in runs) for k in range(3))
(a, a_cpu, a_mb), (b, b_cpu, b_mb) = medians(without), medians(with_)
# A session's periodic checkpoints stop the render while the process's
# snapshot is taken; a plain render's journal appends rows on a thread of its
# own (no stop).
line = (r", ([0-9]+) points, ([0-9.]+) MB, (written whole|([0-9.]+) MB of it changed and appended), "
        r"the render stopped ([0-9]+) ms, written in [0-9]+ ms(?: \(([0-9]+) ms of processor time\))?")
periodic = [m for l in open(with_err) if (m := re.search(line, l))]
# What the checkpoints wrote, as a share of the state they kept.
kept_mb = sum(float(m.group(2)) for m in periodic)
wrote_mb = sum(float(m.group(4) or m.group(2)) for m in periodic)
share = f"{wrote_mb / kept_mb:.2f}" if periodic else "-"
appends = [m for l in open(with_err) if (m := re.search(r"checkpoint: ([0-9]+) rows appended", l))]
per_point = f"{float(periodic[-1].group(2)) * 1e6 / int(periodic[-1].group(1)):.1f}" if periodic else "-"
stall = str(max(int(m.group(5)) for m in periodic)) if periodic else "-"
# The processor time a checkpoint's writer took, on average.
writers = [int(m.group(6)) for m in periodic if m.group(6)]
writer = f"{sum(writers) / len(writers):.0f}" if writers else "-"
if appends:
    periodic, per_point, share, stall, writer = appends, "12.0", "-", "0", "-"
if kept:
    c, c_cpu, _ = medians(kept)
    last = [m for l in open(kept_err) if (m := re.search(r", [0-9.]+ MB(?:, written whole|, [0-9.]+ MB of it changed and appended)?, written in ([0-9]+) ms", l))]
    kept_cols = f"{c:10.2f} {c / a:6.3f}x {c_cpu / a_cpu:6.3f}x"
    last_ms = last[-1].group(1) if last else "-"
else:
    kept_cols, last_ms = f"{'-':>10} {'-':>7} {'-':>7}", "-"
print(f"{name:<8} {kind:<6} {a:10.2f} {b:10.2f} {b / a:6.3f}x {b_cpu / a_cpu:6.3f}x {kept_cols} {len(periodic):6d} {per_point:>9} {share:>8} {stall:>9} {writer:>9} {last_ms:>8} {a_mb:8.0f} {b_mb:8.0f}")
EOF
  done
done
