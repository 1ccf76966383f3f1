#!/usr/bin/env bash
# The test suite: installs ONNX Runtime's library (scripts/install-ort.sh) unless ORT_DYLIB_PATH
# already names one, and Node.js/npm from Debian's packages if missing, then runs `cargo test --release` (reusing the README's first
# command's release build of the dependencies) with any extra arguments, then the Python package's
# tests (scripts/test-python.sh: pinned PyPI packages in a venv, `pip install ./python`, pytest). .ci/run also runs the pixel goldens in the debug
# profile, so results are checked across build profiles.
set -euo pipefail
cd "$(dirname "$0")/.."
if [ -z "${ORT_DYLIB_PATH:-}" ]; then
  ORT_DYLIB_PATH=$(bash scripts/install-ort.sh)
  export ORT_DYLIB_PATH
fi
# tests/foxglove.rs validates MCAP messages with Node (npm's @foxglove/schemas and ajv).
if ! command -v npm >/dev/null 2>&1; then
  if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq nodejs npm >/dev/null
  else
    echo "test.sh: tests/foxglove.rs needs Node.js and npm (install them, e.g. apt-get install nodejs npm)" >&2
  fi
fi
cargo test --release "$@"
# The Python package (python/): built by maturin into a virtual environment, then its pytest suite.
bash scripts/test-python.sh
