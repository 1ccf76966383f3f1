#!/usr/bin/env bash
# Refreshes a trained-policy golden: goldens/NAME (`vsn golden RUN --checkpoint UPDATE`: the run's
# train.json, updates table and one checkpoint, without the step records, sealed as a golden) and
# goldens/NAME-TESTSET.json (its evaluation on TESTSET under each reported mode, every episode's
# hash included), which tests/train.rs requires `vsn eval --checkpoint goldens/NAME` (a maze or a
# house test set) to reproduce exactly. Run only on purpose,
# and say why in the commit.
#   usage: tools/update_training_golden.sh NAME TESTSET RUN UPDATE [EVAL FLAGS...]
#          tools/update_training_golden.sh NAME TESTSET --evals-only [EVAL FLAGS...]   (keep the checkpoint)
#   e.g.   tools/update_training_golden.sh s3-cpu paper-s3 runs/s3-cpu 40
#          tools/update_training_golden.sh s5-cpu-geodesic paper-s5 runs/s5 120 --reward geodesic
#          tools/update_training_golden.sh house-chair-stable house-chair runs/house-chair-stable 800
set -euo pipefail
cd "$(dirname "$0")/.."
usage="usage: tools/update_training_golden.sh NAME TESTSET (RUN UPDATE | --evals-only) [EVAL FLAGS...]"
name=${1:?$usage}
testset=${2:?$usage}
source=${3:?$usage}
shift 3
cargo build --release
vsn="${CARGO_TARGET_DIR:-target}/release/vsn"
out=goldens/$name
if [ "$source" != --evals-only ]; then
  update=${1:?$usage}
  shift
  # A golden copy (vsn golden): the checkpoint, train.json and the updates table, sealed as a
  # golden so that vsn verify checks what it keeps and not the step records it leaves behind.
  rm -rf "$out"
  "$vsn" golden "$source" --checkpoint "$update" --out "$out"
fi
modes=(egreedy:0.2 argmax sample)
evaluate=("$vsn" eval)
{
  echo "{"
  for i in "${!modes[@]}"; do
    m=${modes[$i]}
    sep=$([ "$i" -lt $((${#modes[@]} - 1)) ] && echo , || true)
    printf '  "%s": %s%s\n' "$m" "$("${evaluate[@]}" --checkpoint "$out" --testset "$testset" --mode "$m" "$@" --json --per-episode)" "$sep"
  done
  echo "}"
} > "goldens/$name-$testset.json"
sha256sum "$out"/checkpoints/*.safetensors
echo "wrote $out and goldens/$name-$testset.json"
