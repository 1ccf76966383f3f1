#!/usr/bin/env bash
# Refreshes goldens/s3-cpu (the trained S3 policy) from a training run's checkpoint, and
# goldens/s3-cpu-paper-s3.json (its evaluation on paper-s3 under each reported mode), which
# tests/train.rs requires `vsn eval --checkpoint goldens/s3-cpu` to reproduce exactly.
# Run only on purpose, and say why in the commit.
#   usage: tools/update_training_golden.sh RUN UPDATE     (e.g. runs/s3-cpu 60)
#          tools/update_training_golden.sh --evals-only   (keep the checkpoint, re-evaluate it)
set -euo pipefail
cd "$(dirname "$0")/.."
usage="usage: tools/update_training_golden.sh RUN UPDATE | --evals-only"
cargo build --release
out=goldens/s3-cpu
if [ "${1:?$usage}" != --evals-only ]; then
  run=$1
  update=$(printf '%06d' "${2:?$usage}")
  rm -rf "$out" && mkdir -p "$out/checkpoints"
  cp "$run/train.json" "$out/"
  cp "$run/checkpoints/update-$update.safetensors" "$run/checkpoints/update-$update.json" "$out/checkpoints/"
  chmod 644 "$out"/checkpoints/*
fi
modes=(egreedy:0.2 argmax sample)
{
  echo "{"
  for i in "${!modes[@]}"; do
    m=${modes[$i]}
    sep=$([ "$i" -lt $((${#modes[@]} - 1)) ] && echo , || true)
    printf '  "%s": %s%s\n' "$m" "$(target/release/vsn eval --checkpoint "$out" --testset paper-s3 --mode "$m" --json --per-episode)" "$sep"
  done
  echo "}"
} > goldens/s3-cpu-paper-s3.json
sha256sum "$out"/checkpoints/*.safetensors
echo "wrote $out and goldens/s3-cpu-paper-s3.json"
