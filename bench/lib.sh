# Shared by the bench scripts: source it, then set IDLE_WAIT (seconds, 0 to skip).

# The calling script's header comment, which is its help, to stderr; exits 2.
usage() {
  sed -n '2,/^set -eu/p' "$0" | sed '$d; s/^# \{0,1\}//' >&2
  exit 2
}

# For scripts that take at most one argument, a folder: help on -h/--help, usage
# on more than one.
at_most_one_argument() {
  case "${1:-}" in -h|--help) usage ;; esac
  [ $# -le 1 ] || usage
}

# The folder ARG, or DEFAULT without one, as an absolute path; exits 2 when it
# does not exist.
folder_arg() { # DEFAULT [ARG]
  local dir=${2:-$1}
  [ -d "$dir" ] || { echo "${0##*/}: $dir: no such folder; give it as the argument" >&2; exit 2; }
  (cd "$dir" && pwd)
}

# The scene NAME in $SCENEDIR: NAME.nff, NAME.nff.gz or NAME.toml; exits 2 without one.
scene_file() {
  for f in "$SCENEDIR/$1.nff" "$SCENEDIR/$1.nff.gz" "$SCENEDIR/$1.toml"; do [ -f "$f" ] && { echo "$f"; return; }; done
  echo "${0##*/}: no $1.nff(.gz) or $1.toml in $SCENEDIR" >&2; exit 2
}

busy_jiffies() { awk '/^cpu /{print $2+$3+$4+$7+$8}' /proc/stat; }

# Waits until the CPUs have been >= 90 % idle for one second, for at most IDLE_WAIT s:
# the machines are shared, and a run that starts under load measures the load.
wait_idle() {
  [ "$IDLE_WAIT" -gt 0 ] || return 0
  local n ticks start b0 b1 limit
  n=$(nproc); ticks=$(getconf CLK_TCK); start=$(date +%s)
  limit=$(( ticks * n / 10 ))
  while :; do
    b0=$(busy_jiffies); sleep 1; b1=$(busy_jiffies)
    [ $(( b1 - b0 )) -le "$limit" ] && return 0
    if [ $(( $(date +%s) - start )) -ge "$IDLE_WAIT" ]; then
      echo "${0##*/}: warning: machine still busy after ${IDLE_WAIT}s ($(( 100 * (b1 - b0) / (ticks * n) ))% CPU), measuring anyway" >&2
      return 0
    fi
  done
}
