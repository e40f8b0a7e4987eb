#!/bin/bash
# Joins the shares of deploy/slurm/bake.sbatch into the finished lightmaps. Submit it
# with --dependency=afterok:ARRAY_JOB_ID so it runs once every task succeeded:
#
#   sbatch --dependency=afterok:$jid deploy/slurm/merge.sbatch SCENE.gltf /shared/bake
#
# It refuses (and writes nothing) when a share is missing, or when shares of other
# inputs or settings lie beside them; the error names the shares to re-run.
#SBATCH --job-name=lamplight-merge
#SBATCH --cpus-per-task=2
#SBATCH --output=lamplight-merge-%j.out
set -euo pipefail
if [ $# -lt 2 ]; then
    echo "usage: sbatch --dependency=afterok:JOB $0 SCENE OUT" >&2
    exit 2
fi
if [ -n "${SLURM_CPUS_PER_TASK:-}" ]; then
    export RAYON_NUM_THREADS=$SLURM_CPUS_PER_TASK
fi
"${LAMPLIGHT:-lamplight}" bake-merge "$1" --out "$2"
"${LAMPLIGHT:-lamplight}" bake-status "$2"
