#!/usr/bin/env bash
# The 10,000-episode dataset, end to end: a random agent on a vsn-s5 maze stream (100 episodes
# to a file, no observations) recorded in one process, verified, opened in DuckDB, recorded
# again as 4 shards in 4 processes and merged; prints the timings, the size and both content
# hashes (they must be equal). Needs a release build; DuckDB from PyPI into target/python-venv.
#   usage: benches/dataset_10k.sh [WORK_DIR] [EPISODES]
set -euo pipefail
cd "$(dirname "$0")/.."
work=${1:-target/dataset-10k}
n=${2:-10000}
vsn=target/release/vsn
[ -x $vsn ] || cargo build --release
rm -rf "$work" && mkdir -p "$work"
flags=(--mazes vsn-s5 --seed 0 --episodes "$n" --no-observe)
t() { local s; s=$(date +%s.%N); "$@"; echo "$(echo "$(date +%s.%N) - $s" | bc)"; }
echo "record:  $(t $vsn record "${flags[@]}" --out "$work/full" --json | tail -1) s"
echo "verify:  $(t $vsn verify "$work/full" | tail -1) s"
echo "size:    $(du -sb "$work/full" | cut -f1) bytes in $(find "$work/full" -type f | wc -l) files"
py=target/python-venv/bin/python
[ -x $py ] || { python3 -m venv target/python-venv && $py -m pip install -q duckdb==2.0.1 pyarrow==26.0.1; }
$py - "$work/full" <<'PY'
import sys, time, duckdb
d = sys.argv[1]
t = time.time()
eps, steps, sr = duckdb.sql(f"select count(*), sum(length + 1), avg(success::int) from read_parquet('{d}/episodes/*.parquet')").fetchall()[0]
n = duckdb.sql(f"select count(*) from read_parquet('{d}/steps/*.parquet')").fetchall()[0][0]
print(f"duckdb:  {eps} episodes, {n} step rows ({steps} by the episodes table), success rate {sr:.3f}, {time.time() - t:.2f} s")
PY
start=$(date +%s.%N)
for k in 0 1 2 3; do $vsn record "${flags[@]}" --shard "$k/4" --out "$work/shard-$k" >/dev/null & done
wait
echo "shards:  $(echo "$(date +%s.%N) - $start" | bc) s (4 processes)"
echo "merge:   $(t $vsn merge "$work"/shard-* --out "$work/merged" | tail -1) s"
for run in full merged; do
  echo "$run: $(python3 -c "import json,sys; print(json.load(open(sys.argv[1]))['content_hash'])" "$work/$run/manifest.json")"
done
