#!/usr/bin/env bash
# The test suite, saying what it installs as it goes: ONNX Runtime's library (scripts/install-ort.sh:
# the onnxruntime wheel from PyPI into ~/.cache/vsn) unless ORT_DYLIB_PATH already names one, and
# Node.js/npm from Debian's packages if missing; then `cargo test --release` (reusing the README's
# first command's release build of the dependencies) with any extra arguments; then the Python
# package's tests (scripts/test-python.sh: its abi3 wheel built by maturin, installed with the
# pinned PyPI packages into a venv without the Rust toolchain on PATH, pytest). .ci/run also runs
# the pixel goldens in the debug profile, so results are checked across build profiles.
set -euo pipefail
cd "$(dirname "$0")/.."
if [ -z "${ORT_DYLIB_PATH:-}" ]; then
  echo "test.sh: ONNX Runtime: scripts/install-ort.sh (the onnxruntime wheel's library from PyPI, cached in ~/.cache/vsn)"
  ORT_DYLIB_PATH=$(bash scripts/install-ort.sh)
  export ORT_DYLIB_PATH
fi
echo "test.sh: ONNX Runtime library $ORT_DYLIB_PATH"
# tests/foxglove.rs validates MCAP messages with Node (npm's @foxglove/schemas and ajv).
if ! command -v npm >/dev/null 2>&1; then
  if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
    echo "test.sh: apt-get install nodejs npm (tests/foxglove.rs validates MCAP messages with Node)"
    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq nodejs npm >/dev/null
  else
    echo "test.sh: tests/foxglove.rs needs Node.js and npm (install them, e.g. apt-get install nodejs npm)" >&2
  fi
fi
echo "test.sh: cargo test --release $*"
cargo test --release "$@"
# The Python package (python/): its wheel, then its pytest suite (scripts/test-python.sh says each step).
bash scripts/test-python.sh
