#!/bin/bash
# A Slurm job array over a crescendo tile plan: array index I renders task I.
#
#   crescendo plan scene.nff --out-dir plan          # prints its tasks: N
#   sbatch --array=0-$((N - 1))%P crescendo-tiles.sbatch plan [more render flags, e.g. --steps "..."]
#   crescendo merge plan -o frame.png --watch
#
# Plan more tiles than the P tasks that run at once (`%P`: the slots you give
# the job): Slurm starts the next tile as a slot frees, so slots that drew
# cheaper tiles take more of them and all finish close together.
#
# The plan folder must be on a file system every node sees. A task that is
# preempted, requeued or run again resumes from its checkpoint (plan/tiles/I.ckpt):
# on SIGTERM crescendo saves one and exits. Set CRESCENDO to the binary if it is
# not on the nodes' PATH.
#SBATCH --job-name=crescendo-tiles
#SBATCH --cpus-per-task=2
#SBATCH --requeue
#SBATCH --open-mode=append
#SBATCH --output=crescendo-tiles-%A_%a.out
#SBATCH --signal=B:TERM@120
set -euo pipefail
plan=${1:?usage: sbatch --array=0-N%P crescendo-tiles.sbatch PLANDIR [render flags]}
shift
: "${SLURM_ARRAY_TASK_ID:?run as a job array: sbatch --array=0-N}"
# exec: crescendo is the batch step's process, so Slurm's signals reach it.
exec "${CRESCENDO:-crescendo}" render --plan "$plan" --tile "$SLURM_ARRAY_TASK_ID" \
    --threads "${SLURM_CPUS_PER_TASK:-1}" "$@"
