#!/usr/bin/env bash
# Merges the shards written by deploy/slurm/record.sbatch into one run and verifies it; its
# content hash equals the one-machine recording's.
#SBATCH --job-name=vsn-merge
#SBATCH --output=runs/slurm-merge-%j.log
set -euo pipefail
vsn merge runs/s3-seed7-shard-* --out runs/s3-seed7
vsn verify runs/s3-seed7
