#!/usr/bin/env bash
# Records one shard of a run on a cluster node. The shard index comes from the scheduler:
# Slurm array jobs set SLURM_ARRAY_TASK_ID (and SLURM_ARRAY_TASK_COUNT), Kubernetes Indexed
# Jobs set JOB_COMPLETION_INDEX; VSN_SHARD_INDEX / VSN_SHARDS override either.
#   Usage: deploy/run-shard.sh OUT_PREFIX [vsn record flags...]
# writes OUT_PREFIX-K (e.g. runs/s3-seed7-shard-0); merge them with `vsn merge OUT_PREFIX-* --out RUN`.
set -euo pipefail
prefix=${1:?usage: deploy/run-shard.sh OUT_PREFIX [vsn record flags...]}
shift
index=${VSN_SHARD_INDEX:-${SLURM_ARRAY_TASK_ID:-${JOB_COMPLETION_INDEX:-}}}
count=${VSN_SHARDS:-${SLURM_ARRAY_TASK_COUNT:-}}
if [ -z "$index" ] || [ -z "$count" ]; then
  echo "run-shard: no shard index/count (set by Slurm arrays or Kubernetes Indexed Jobs; or VSN_SHARD_INDEX and VSN_SHARDS)" >&2
  exit 2
fi
vsn=${VSN:-vsn}
out="$prefix-$index"
if [ -f "$out/manifest.json" ]; then
  # A rescheduled task continues its shard instead of starting over.
  exec "$vsn" record --resume "$out"
fi
exec "$vsn" record --shard "$index/$count" --out "$out" "$@"
