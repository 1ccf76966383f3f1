#!/usr/bin/env bash
# The test suite: installs ONNX Runtime's library (scripts/install-ort.sh) unless ORT_DYLIB_PATH
# already names one, then runs `cargo test` with any extra arguments.
set -euo pipefail
cd "$(dirname "$0")/.."
if [ -z "${ORT_DYLIB_PATH:-}" ]; then
  ORT_DYLIB_PATH=$(bash scripts/install-ort.sh)
  export ORT_DYLIB_PATH
fi
exec cargo test "$@"
