#!/usr/bin/env bash
# The farm under a real scheduler: starts a single-node Slurm on this machine
# (munged, slurmctld, slurmd from Debian's slurm-wlm and munge, on a private
# socket and ports), submits crescendo-tiles.sbatch as an array of 12 tiles
# throttled to 2 at a time (`%2`), checks that no more ever run at once, kills
# one task midway with SIGKILL and requeues it, waits, merges, and compares the
# frame with the one-machine render. Stops every daemon it started.
#
#   deploy/slurm/test-local.sh [CRESCENDO-BINARY]
#
# Run by `cargo test` (crates/cli/tests/slurm.rs); needs root (the daemons run as root).
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
repo=$(cd "$here/../.." && pwd)
bin=$(realpath "${1:-$repo/target/release/crescendo}")
work=$(mktemp -d /tmp/crescendo-slurm.XXXXXX)
scene="$repo/scenes/spd/balls.nff.gz"
# Every cell split down to a pixel: the conventional image, so the merge must
# match the one-machine render bit for bit; large enough for a task to be killed midway.
steps="depth=1; depth=5; cell=16 min-cell=1 tolerance=0 depth=5"
size=2560x1920
tiles=12
slots=2

pids=()
stop() {
    for pid in "${pids[@]}"; do kill "$pid" 2>/dev/null || true; done
    for pid in "${pids[@]}"; do
        for _ in $(seq 100); do kill -0 "$pid" 2>/dev/null || break; sleep 0.05; done
        kill -9 "$pid" 2>/dev/null || true
    done
    rm -rf "$work"
}
trap stop EXIT
fail() { echo "slurm test: $*" >&2; for f in "$work"/log/*; do echo "== $f" >&2; tail -20 "$f" >&2; done; exit 1; }

# A private munge and Slurm: their own key, socket, state and ports.
mkdir -p "$work"/{munge,state,spool,log}
chmod 700 "$work/munge"
mungekey --create --keyfile="$work/munge/key" 2>/dev/null || dd if=/dev/urandom of="$work/munge/key" bs=1 count=1024 2>/dev/null
chmod 600 "$work/munge/key"
munged --force --key-file="$work/munge/key" --socket="$work/munge/sock" \
    --pid-file="$work/munge/pid" --log-file="$work/log/munged.log" --seed-file="$work/munge/seed"
pids+=("$(cat "$work/munge/pid")")
host=$(hostname -s)
port=$((20000 + $$ % 20000))
cat > "$work/slurm.conf" <<CONF
ClusterName=crescendo-test
SlurmctldHost=$host
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
AuthInfo=socket=$work/munge/sock
CredType=cred/munge
StateSaveLocation=$work/state
SlurmdSpoolDir=$work/spool
SlurmctldPidFile=$work/slurmctld.pid
SlurmdPidFile=$work/slurmd.pid
SlurmctldLogFile=$work/log/slurmctld.log
SlurmdLogFile=$work/log/slurmd.log
SlurmctldPort=$port
SlurmdPort=$((port + 1))
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
MpiDefault=none
ReturnToService=2
JobRequeue=1
NodeName=$host CPUs=$(nproc) State=UNKNOWN
PartitionName=test Nodes=$host Default=YES MaxTime=INFINITE State=UP
CONF
export SLURM_CONF="$work/slurm.conf"
slurmctld -f "$SLURM_CONF"
slurmd -f "$SLURM_CONF"
for _ in $(seq 100); do [ -s "$work/slurmctld.pid" ] && [ -s "$work/slurmd.pid" ] && break; sleep 0.1; done
pids+=("$(cat "$work/slurmctld.pid")" "$(cat "$work/slurmd.pid")")
for _ in $(seq 100); do sinfo -h -o %t 2>/dev/null | grep -q idle && break; sleep 0.2; done
sinfo -h -o %t | grep -q idle || fail "the node did not come up"

"$bin" plan "$scene" --rects --tiles $tiles --size $size --align 16 --out-dir "$work/plan" > /dev/null
cd "$work"
job=$(sbatch --parsable --array=0-$((tiles - 1))%$slots --cpus-per-task=1 --output="$work/log/task-%a.txt" \
    --export=ALL,CRESCENDO="$bin" "$here/crescendo-tiles.sbatch" "$work/plan" \
    --steps "$steps" --checkpoint-every 0.1)
victim=$((tiles - 1))
# How many of the array run at once, sampled until it ends: never above the throttle.
(
    most=0
    while :; do
        running=$(squeue -h -j "$job" -t R -o %i 2>/dev/null | wc -l)
        [ "$running" -gt "$most" ] && most=$running && echo "$most" > "$work/most-running"
        [ -z "$(squeue -h -j "$job" 2>/dev/null)" ] && break
        sleep 0.05
    done
) &
sampler=$!

# The last task, once it has saved a checkpoint and before it is done: SIGKILL.
state() { squeue -h -j "${job}_$victim" -o %t 2>/dev/null || true; }
for _ in $(seq 3000); do
    [ "$(state)" = R ] && [ -s "$work/plan/tiles/$(printf %04d $victim).ckpt" ] && break
    sleep 0.02
done
[ "$(state)" = R ] || fail "task $victim never ran with a checkpoint"
# --full: the batch step itself (crescendo, exec'd by the script), not only job steps.
scancel --full --signal=KILL "${job}_$victim"
for _ in $(seq 250); do [ -z "$(state)" ] && break; sleep 0.02; done
[ -z "$(state)" ] || fail "task $victim was not killed"
grep -q "steps -> " "$work/log/task-$victim.txt" && fail "task $victim finished before it was killed"
# slurmd takes a credential made in the second the killed task's was revoked,
# or before, as revoked too ("Job credential revoked"): a requeue within that
# second would be killed at once.
sleep 2
scontrol requeue "${job}_$victim"
# A requeued task waits two minutes by default: start it now.
scontrol update jobid="${job}_$victim" StartTime=now

for _ in $(seq 600); do [ -z "$(squeue -h -j "$job" 2>/dev/null)" ] && break; sleep 0.2; done
[ -z "$(squeue -h -j "$job")" ] || fail "the job array did not finish"
wait "$sampler" || true
most=$(cat "$work/most-running" 2>/dev/null || echo 0)
[ "$most" -le "$slots" ] || fail "$most tasks ran at once, above the throttle of $slots"
grep -q "resuming" "$work/log/task-$victim.txt" || fail "the requeued task did not resume from its checkpoint"

"$bin" merge "$work/plan" -o "$work/merged.png"
"$bin" render "$scene" --size $size --steps "$steps" --out-dir "$work/one" > /dev/null 2>&1
cmp "$work/merged.png" "$work/one/step-03.png" || fail "the merged frame differs from the one-machine render"
echo "slurm test: task $victim, killed midway and requeued, said: $(grep -m1 resuming "$work/log/task-$victim.txt")"
echo "slurm test: $tiles tiles on $slots slots (never more running), task $victim killed midway and requeued: merged frame identical"
