#!/usr/bin/env bash
# The recording pipeline beside the engine, in one run on this machine: `vsn bench`'s env step
# with an 80x60 and a 224x224 frame on all threads, then `vsn record --mazes vsn-s3` without
# stored images and with them at 80x60 and 224x224, `vsn verify` beside OpenSSL's SHA-256 of the
# same files (one thread, reading them as verify does; `vsn verify --no-decode` too), and `vsn replay`, each on 1 thread and on
# all (`--threads`; RAYON_NUM_THREADS for verify and replay), and on 1 thread pinned to one core (`taskset -c 0`, where
# taskset exists: a command's own helper threads, such as record's writer, then share that core). Prints a Markdown table: wall time, steps/s, the ratio to the engine's rate at the same
# frame size (verify: MB/s and its ratio to SHA-256's), and peak RSS (GNU time).
#   Usage: benches/pipeline.sh [EPISODES [EPISODES_224]]   (default 200 and 200; release build)
set -euo pipefail
cd "$(dirname "$0")/.."
episodes=${1:-200}
episodes_224=${2:-$episodes}
cargo build --release --quiet
vsn="${CARGO_TARGET_DIR:-target}/release/vsn"
all=$(nproc)
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT

bench=$("$vsn" bench --json --no-encoder --steps 20000 --render-steps 3000 --record-episodes 2 --dataset-episodes 20)
rate() { python3 -c "import json,sys; print(json.loads(sys.argv[1])['$1'])" "$bench"; }
engine_80=$(rate render_80x60_steps_per_s_all_threads)
engine_224=$(rate render_224x224_steps_per_s_all_threads)
echo "vsn bench, all $all threads: env step + 80x60 frame $engine_80 steps/s, + 224x224 frame $engine_224 steps/s"
echo
echo "| command | threads | wall s | steps/s or MB/s | ratio | peak RSS MB |"
echo "|---|---:|---:|---:|---:|---:|"

# Runs "$@" under GNU time; sets wall (s) and rss (MB).
timed() {
  /usr/bin/time -f "%e %M" -o "$tmp/time" "$@" >/dev/null
  read -r wall rss_kb <"$tmp/time"
  rss=$((rss_kb / 1024))
}
report() { python3 -c "import json,sys; print(json.load(open(sys.argv[1]))['report'][sys.argv[2]])" "$@"; }
row() { printf '| %s | %s | %s | %s | %s | %s |\n' "$@"; }
ratio() { python3 -c "import sys; print(f'{float(sys.argv[1]) / float(sys.argv[2]):.3f}')" "$1" "$2"; }
per_s() { python3 -c "import sys; print(f'{float(sys.argv[1]) / float(sys.argv[2]):.0f}')" "$1" "$2"; }

for spec in "80x60 none $episodes" "80x60 images $episodes" "224x224 images $episodes_224"; do
  read -r size what n <<<"$spec"
  engine=$engine_80
  [ "$size" = 224x224 ] && engine=$engine_224
  flags=(--observe "$size")
  [ "$what" = images ] && flags+=(--images)
  for pool in core 1 "$all"; do
    # "core": one thread on one core; otherwise `pool` threads on every core.
    pin=() threads=$pool
    if [ "$pool" = core ]; then
      command -v taskset >/dev/null || continue
      pin=(taskset -c 0) threads="1, one core"
    fi
    count=${threads%%,*}
    run="$tmp/run-$size-$what-$pool"
    timed "${pin[@]}" "$vsn" record --mazes vsn-s3 --episodes "$n" "${flags[@]}" --threads "$count" --out "$run"
    "$vsn" verify "$run" --json >"$tmp/verify.json"
    steps=$(report "$tmp/verify.json" steps)
    rate=$(per_s "$steps" "$wall")
    row "record $size, images: $what, $n episodes" "$threads" "$wall" "$rate steps/s" "$(ratio "$rate" "$engine")" "$rss"
    if [ "$what" = images ]; then
      bytes=$(report "$tmp/verify.json" bytes)
      mapfile -t files < <(find "$run" -name '*.parquet' -o -name '*.mcap')
      /usr/bin/time -f "%e" -o "$tmp/sha" sh -c 'cat "$@" | openssl dgst -sha256 >/dev/null' sh "${files[@]}"
      sha_mb=$(per_s "$((bytes / 1000000))" "$(cat "$tmp/sha")")
      timed "${pin[@]}" env RAYON_NUM_THREADS="$count" "$vsn" verify "$run"
      mb=$(per_s "$((bytes / 1000000))" "$wall")
      row "verify $size ($((bytes / 1000000)) MB; OpenSSL SHA-256: $sha_mb MB/s)" "$threads" "$wall" "$mb MB/s" "$(ratio "$mb" "$sha_mb")" "$rss"
      timed "${pin[@]}" env RAYON_NUM_THREADS="$count" "$vsn" verify --no-decode "$run"
      mb=$(per_s "$((bytes / 1000000))" "$wall")
      row "verify --no-decode $size" "$threads" "$wall" "$mb MB/s" "$(ratio "$mb" "$sha_mb")" "$rss"
      timed "${pin[@]}" env RAYON_NUM_THREADS="$count" "$vsn" replay "$run"
      rate=$(per_s "$steps" "$wall")
      row "replay $size (verify included)" "$threads" "$wall" "$rate steps/s" "$(ratio "$rate" "$engine")" "$rss"
    fi
    rm -rf "$run"
  done
done
