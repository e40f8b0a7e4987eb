#!/bin/bash
# One share of a lamplight lightmap bake per task of a Slurm job array.
#
#   export LAMPLIGHT_BAKE_SHARES=8           # the bake's share count, kept for re-runs
#   jid=$(sbatch --parsable --array=0-7 deploy/slurm/bake.sbatch SCENE.gltf /shared/bake [bake flags])
#   sbatch --dependency=afterok:$jid deploy/slurm/merge.sbatch SCENE.gltf /shared/bake
#
# Task I bakes share I/N (`lamplight bake --tile auto`) into OUT/shares/ on the shared
# file system. A share already finished for the same inputs prints "up to date" and
# exits at once, so re-submitting the whole array only redoes what is missing; one
# failed task is re-run alone with `sbatch --array=I ...` (the count then comes from
# LAMPLIGHT_BAKE_SHARES, which sbatch exports to the job). `lamplight bake-status OUT`
# shows what is done, missing or stale. Every task must use the same scene and flags.
#
# LAMPLIGHT: the lamplight binary (default: `lamplight` on PATH).
#SBATCH --job-name=lamplight-bake
#SBATCH --cpus-per-task=4
#SBATCH --output=lamplight-bake-%A_%a.out
set -euo pipefail
if [ $# -lt 2 ]; then
    echo "usage: sbatch --array=0-(N-1) $0 SCENE OUT [lamplight bake flags...]" >&2
    exit 2
fi
scene=$1 out=$2
shift 2
# One rayon worker per CPU Slurm gave the task (the bake is the same on any count).
if [ -n "${SLURM_CPUS_PER_TASK:-}" ]; then
    export RAYON_NUM_THREADS=$SLURM_CPUS_PER_TASK
fi
exec "${LAMPLIGHT:-lamplight}" bake "$scene" --out "$out" --tile auto --quiet "$@"
