#!/usr/bin/env bash
# A Slurm array job: one task per shard of one recording (here 4 shards of paper-s3, seed 7,
# 80x60 observations), then a dependent job merges them:
#   jobid=$(sbatch --parsable deploy/slurm/record.sbatch)
#   sbatch --dependency=afterok:$jobid deploy/slurm/merge.sbatch
# Each task reads its index from SLURM_ARRAY_TASK_ID (deploy/run-shard.sh). Put `vsn` on the
# PATH of every node (cargo install --path .) and runs/ on a shared file system.
#SBATCH --job-name=vsn-record
#SBATCH --array=0-3
#SBATCH --cpus-per-task=2
#SBATCH --output=runs/slurm-%A_%a.log
set -euo pipefail
mkdir -p runs
deploy/run-shard.sh runs/s3-seed7-shard --testset paper-s3 --seed 7 --observe 80x60 --threads "${SLURM_CPUS_PER_TASK:-0}"
