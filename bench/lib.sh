# Shared by the bench scripts: source it, then set IDLE_WAIT (seconds, 0 to skip).

# The calling script's header comment, which is its help, to stderr; exits 2.
usage() {
  sed -n '2,/^set -eu/p' "$0" | sed '$d; s/^# \{0,1\}//' >&2
  exit 2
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
