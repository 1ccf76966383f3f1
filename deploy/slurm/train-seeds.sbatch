#!/usr/bin/env bash
# A Slurm array job: a seed sweep of one training configuration, one task per seed (here the
# navigation reward with ε-greedy exploration of Table II, seeds 0 to 4), each writing
# runs/nav/seed-K; then `vsn table runs/nav/seed-*` gives the row over seeds:
#   sbatch deploy/slurm/train-seeds.sbatch
# Each task reads its index from SLURM_ARRAY_TASK_ID (deploy/run-seeds.sh). Put `vsn` on the
# PATH of every node (cargo install --path .) and runs/ on a shared file system.
#SBATCH --job-name=vsn-train-seeds
#SBATCH --array=0-4
#SBATCH --cpus-per-task=2
#SBATCH --output=runs/slurm-%A_%a.log
set -euo pipefail
mkdir -p runs
deploy/run-seeds.sh configs/s5-cpu-navigation.toml 0..5 runs/nav --threads "${SLURM_CPUS_PER_TASK:-0}"
