#!/usr/bin/env bash
# Trains one shard of a seed sweep on a cluster node: task K of N trains the K-th block of the
# seeds into OUT/seed-S, each an ordinary training run (the same bytes as one machine's sweep).
# The shard index comes from the scheduler: Slurm array jobs set SLURM_ARRAY_TASK_ID (and
# SLURM_ARRAY_TASK_COUNT), Kubernetes Indexed Jobs set JOB_COMPLETION_INDEX; VSN_SHARD_INDEX /
# VSN_SHARDS override either. A rescheduled task resumes its runs where they stopped.
#   Usage: deploy/run-seeds.sh CONFIG SEEDS OUT [vsn train flags...]   e.g. configs/s5-cpu-navigation.toml 0..5 runs/nav
set -euo pipefail
usage="usage: deploy/run-seeds.sh CONFIG SEEDS OUT [vsn train flags...]"
config=${1:?$usage}
seeds=${2:?$usage}
out=${3:?$usage}
shift 3
index=${VSN_SHARD_INDEX:-${SLURM_ARRAY_TASK_ID:-${JOB_COMPLETION_INDEX:-}}}
count=${VSN_SHARDS:-${SLURM_ARRAY_TASK_COUNT:-}}
if [ -z "$index" ] || [ -z "$count" ]; then
  echo "run-seeds: no shard index/count (set by Slurm arrays or Kubernetes Indexed Jobs; or VSN_SHARD_INDEX and VSN_SHARDS)" >&2
  exit 2
fi
exec "${VSN:-vsn}" train --config "$config" --seeds "$seeds" --shard "$index/$count" --out "$out" "$@"
