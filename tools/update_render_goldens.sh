#!/usr/bin/env bash
# Regenerates goldens/render.json: pixel hashes of `vsn render` at fixed poses.
# Run only on purpose (a renderer change that is meant to change pixels), and say why in the
# commit message.   Usage: tools/update_render_goldens.sh
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release --quiet
vsn=${CARGO_TARGET_DIR:-target}/release/vsn
cases=(
  "paper-s3 0 ego 80x60 -"
  "paper-s3 0 ego 80x60 1,1"
  "paper-s3 0 ego 80x60 1,1,2,2,0"
  "paper-s3 5 ego 80x60 1,1,2,2,2,0,0,2"
  "paper-s3 0 ego 224x224 1,1,2"
  "paper-s5 3 ego 80x60 2,1,1,2,2,0"
  "paper-s3 0 top 80x60 1,1,2,2,0,2"
  "paper-s3 7 ego 224x224 0,1,0,0,2,0,2,0,0,1,0"
  "paper-s3 9 ego 224x224 2,2,2,0,0,1,0,0,0,0"
  "paper-s5 11 ego 224x224 0,0,2,0,1,0,0,0,2"
  "paper-s3 2 ego 37x23 1,0,0,2,0"
  "paper-s5 4 ego 161x97 2,0,0,0,1,0,2,0"
  "paper-s3 3 ego 223x101 0,0,1,0,0,2,0"
)
{
  echo "["
  sep=""
  for c in "${cases[@]}"; do
    read -r testset maze view size actions <<<"$c"
    [ "$actions" = "-" ] && acts="" || acts="${actions//,/ }"
    hash=$(echo "$acts" | "$vsn" render --testset "$testset" --maze "$maze" --view "$view" --size "$size" --actions - --hash)
    printf '%s  {"testset": "%s", "maze": %s, "view": "%s", "size": "%s", "actions": "%s", "sha256": "%s"}' \
      "$sep" "$testset" "$maze" "$view" "$size" "$acts" "$hash"
    sep=$',\n'
  done
  printf '\n]\n'
} > goldens/render.json
echo "wrote goldens/render.json"
