#!/usr/bin/env bash
# The test suite: installs ONNX Runtime's library (scripts/install-ort.sh) unless ORT_DYLIB_PATH
# already names one, then runs `cargo test --release` (reusing the README's first command's
# release build) with any extra arguments. .ci/run also runs the pixel goldens in the debug
# profile, so results are checked across build profiles.
set -euo pipefail
cd "$(dirname "$0")/.."
if [ -z "${ORT_DYLIB_PATH:-}" ]; then
  ORT_DYLIB_PATH=$(bash scripts/install-ort.sh)
  export ORT_DYLIB_PATH
fi
exec cargo test --release "$@"
