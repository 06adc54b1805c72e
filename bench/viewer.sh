#!/bin/bash
# The viewer's speed, measured two ways on the same scene, size and threads:
#   socket   a Node WebSocket client that draws nothing (bench/viewer-socket.mjs),
#            so no browser shares the tracer's cores: issue 30's viewer target
#   browser  headless chromium (bench/viewer.mjs), the page as a user has it
# and, in the same run, `render --steps auto` for the step `auto` takes.
#
# Usage: bench/viewer.sh [SCENE]
#   SCENE  a scene file (default: the built-in one)
# Env:
#   CLIENT     socket, browser or both (default both: socket, then browser)
#   SIZE       image size (default 512x512)
#   THREADS    threads (default 2)
#   ROUNDS     rounds, each a fresh server and client (default 5); medians are reported
#   CRESCENDO  the binary (default target/release/crescendo, built when missing)
#   CHROMIUM   the browser (default /usr/bin/chromium; CLIENT=socket needs none)
# Needs: node, chromium, and `npm ci` in crates/cli/tests/browser (as .ci/run does;
# run here when playwright-core or ws is missing).
#
# Output (times in ms from the client's clock, medians over ROUNDS):
#   socket client (draws nothing): scene S, WxH, T threads, median of N rounds
#   socket: first frame after connect      the first binary frame, from the moment
#           the client began connecting; "the socket opened at": the handshake done
#   socket: frames a second while refining frames received from the first to the
#           last before the state said refining stopped, over that span; and
#           how many frames that was
#   socket: first frame to refining done   the first frame to the first `state`
#           with `refining` false (after `shown`); "the session's own step": that
#           state's `last_step.elapsed_ms`
#   scene S, WxH, T threads, median of N rounds        (browser, as before:)
#   first image after the page opens   the first tile drawn, from navigation start
#   first tile after a depth change    a `set depth` sent to its first tile drawn
#   updates a second while refining    frames drawn a second, first to last
#   auto to the end: in the page       the first tile to the last drawn; and the
#           session's own step, `last_step.elapsed_ms`
#   render --steps auto (same run)     one run of the CLI, its step's elapsed_ms
set -eu
root=$(cd "$(dirname "$0")/.." && pwd)
. "$root/bench/lib.sh"
at_most_one_argument "$@"
SCENE=${1:+$(realpath "$1")}
CLIENT=${CLIENT:-both}
case "$CLIENT" in socket|browser|both) ;; *) echo "${0##*/}: CLIENT=$CLIENT: socket, browser or both" >&2; exit 2 ;; esac
SIZE=${SIZE:-512x512}; THREADS=${THREADS:-2}; ROUNDS=${ROUNDS:-5}
CRESCENDO=${CRESCENDO:-$root/target/release/crescendo}
cd "$root"
[ -x "$CRESCENDO" ] || cargo build --release -q
modules=crates/cli/tests/browser/node_modules
[ -d $modules/playwright-core ] && [ -d $modules/ws ] || (cd crates/cli/tests/browser && npm ci --no-audit --no-fund)
[ "$CLIENT" = browser ] || node bench/viewer-socket.mjs "$CRESCENDO" "${SCENE:-}" "$SIZE" "$THREADS" "$ROUNDS"
[ "$CLIENT" = socket ] || node bench/viewer.mjs "$CRESCENDO" "${SCENE:-}" "$SIZE" "$THREADS" "$ROUNDS"
work=$(mktemp -d); trap 'rm -rf "$work"' EXIT
"$CRESCENDO" render ${SCENE:+"$SCENE"} --size "$SIZE" --threads "$THREADS" --steps auto --out-dir "$work" >/dev/null 2>&1
python3 -c "import json; print('render --steps auto (same run)      %.0f ms' % json.load(open('$work/stats.json'))['steps'][0]['elapsed_ms'])"
