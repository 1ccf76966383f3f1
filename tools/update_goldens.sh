#!/usr/bin/env bash
# Regenerates the run goldens in goldens/ from fresh recordings. Run only on purpose, when a
# change is meant to alter behaviour, and say why in the commit message.
#   Usage: tools/update_goldens.sh [maze|house|all]   (default: all)
set -euo pipefail
cd "$(dirname "$0")/.."
which=${1:-all}
case "$which" in maze|house|all) ;; *) echo "usage: tools/update_goldens.sh [maze|house|all]" >&2; exit 2 ;; esac
cargo build --release --quiet
vsn="${CARGO_TARGET_DIR:-target}/release/vsn"
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
if [ "$which" != house ]; then
"$vsn" record --testset paper-s3 --agent random --seed 0 --no-observe --out "$tmp/s3" >/dev/null
"$vsn" golden "$tmp/s3" --force --out goldens/random-paper-s3.json
"$vsn" record --testset paper-s5 --agent random --seed 0 --no-observe --out "$tmp/s5" >/dev/null
"$vsn" golden "$tmp/s5" --force --out goldens/random-paper-s5.json
"$vsn" record --testset paper-s3 --agent random --seed 0 --episodes 3 --observe 80x60 --images --out "$tmp/img" >/dev/null
"$vsn" golden "$tmp/img" --force --out goldens/random-paper-s3-images.json
rm -rf fixtures/runs/random-s3-seed2
"$vsn" record --testset paper-s3 --agent random --seed 2 --episodes 6 --no-observe --out fixtures/runs/random-s3-seed2 >/dev/null
echo "wrote fixtures/runs/random-s3-seed2 (docs/analysis.md's run)"
echo "wrote goldens/random-paper-s3.json, goldens/random-paper-s5.json, goldens/random-paper-s3-images.json"
fi
if [ "$which" != maze ]; then
"$vsn" record --testset house-chair --agent random --seed 0 --out "$tmp/house" >/dev/null
"$vsn" golden "$tmp/house" --force --out goldens/random-house-chair.json
"$vsn" record --testset house-multi --stop action --agent random --seed 0 --out "$tmp/multi" >/dev/null
"$vsn" golden "$tmp/multi" --force --out goldens/random-house-multi-stop.json
"$vsn" record --testset house-chair --agent random --seed 0 --episodes 3 --observe 224x224 --images --out "$tmp/house-img" >/dev/null
"$vsn" golden "$tmp/house-img" --force --out goldens/random-house-chair-images.json
echo "wrote goldens/random-house-chair.json, goldens/random-house-multi-stop.json, goldens/random-house-chair-images.json"
fi
