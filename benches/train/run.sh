#!/usr/bin/env bash
# Training speed in rounds: `vsn bench --only-training --json` (the FMA peak, then the S5 recipe's
# 3 updates and the paper's 1 update, each on 1 thread and on all) N times back to back, every
# round printed, then the medians. With --baseline BIN, each round first times BIN (another vsn,
# e.g. an older build) on the S5 recipe's 3 updates on 1 and on all threads under the same load.
# (benches/train/summary.py prints them.)
# Usage: benches/train/run.sh [--rounds N (3)] [--baseline BIN] [--json OUT.json]
set -euo pipefail
cd "$(dirname "$0")/../.."
rounds=3 baseline="" out=""
while [ $# -gt 0 ]; do
  case "$1" in
    --rounds) rounds=$2; shift 2 ;;
    --baseline) baseline=$2; shift 2 ;;
    --json) out=$2; shift 2 ;;
    *) echo "unknown argument '$1' (accepted: --rounds N, --baseline BIN, --json OUT.json)" >&2; exit 2 ;;
  esac
done
cargo build --release --quiet
vsn="${CARGO_TARGET_DIR:-target}/release/vsn"
threads=$(nproc)
scratch=$(mktemp -d)
trap 'rm -rf "$scratch"' EXIT
for r in $(seq 1 "$rounds"); do
  base="{}"
  if [ -n "$baseline" ]; then
    base="{"
    for t in 1 "$threads"; do
      rm -rf "$scratch/run"
      start=$(date +%s.%N)
      last=$("$baseline" train --config configs/s5-cpu-geodesic.toml --out "$scratch/run" --stop-after 3 --threads "$t" --json | tail -1)
      end=$(date +%s.%N)
      steps=$(echo "$last" | python3 -c 'import json, sys; print(json.load(sys.stdin)["env_steps"])')
      base+="\"$t\": $(python3 -c "print($steps / ($end - $start))"),"
    done
    base="${base%,}}"
  fi
  echo "{\"round\": $r, \"load\": $(cut -d' ' -f1 /proc/loadavg), \"baseline_s5_env_steps_per_s\": $base, \"bench\": $("$vsn" bench --only-training --json)}" >> "$scratch/rounds.jsonl"
  python3 benches/train/summary.py round "$scratch/rounds.jsonl"
done
python3 benches/train/summary.py medians "$scratch/rounds.jsonl" ${out:+"$out"}
