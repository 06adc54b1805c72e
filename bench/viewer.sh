#!/bin/bash
# The viewer's speed, measured in headless chromium: the first image after the
# page opens, the first tile after a depth change, updates a second while `auto`
# refines, and the time `auto` takes to finish in the page beside the session's
# own time for that step (and, in the same run, `render --steps auto` for it).
#
# Usage: bench/viewer.sh [SCENE]
#   SCENE  a scene file (default: the built-in one)
# Env:
#   SIZE       image size (default 512x512)
#   THREADS    threads (default 2)
#   ROUNDS     rounds, each a fresh server and page (default 5); medians are reported
#   CRESCENDO  the binary (default target/release/crescendo, built when missing)
#   CHROMIUM   the browser (default /usr/bin/chromium)
# Needs: node, chromium, and `npm ci` in crates/cli/tests/browser (as .ci/run does).
set -eu
root=$(cd "$(dirname "$0")/.." && pwd)
. "$root/bench/lib.sh"
at_most_one_argument "$@"
SCENE=${1:+$(realpath "$1")}
SIZE=${SIZE:-512x512}; THREADS=${THREADS:-2}; ROUNDS=${ROUNDS:-5}
CRESCENDO=${CRESCENDO:-$root/target/release/crescendo}
cd "$root"
[ -x "$CRESCENDO" ] || cargo build --release -q
[ -d crates/cli/tests/browser/node_modules ] || (cd crates/cli/tests/browser && npm ci --no-audit --no-fund)
node bench/viewer.mjs "$CRESCENDO" "${SCENE:-}" "$SIZE" "$THREADS" "$ROUNDS"
work=$(mktemp -d); trap 'rm -rf "$work"' EXIT
"$CRESCENDO" render ${SCENE:+"$SCENE"} --size "$SIZE" --threads "$THREADS" --steps auto --out-dir "$work" >/dev/null 2>&1
python3 -c "import json; print('render --steps auto (same run)      %.0f ms' % json.load(open('$work/stats.json'))['steps'][0]['elapsed_ms'])"
