#!/usr/bin/env bash
# The Python package's speed beside `vsn bench` and Miniworld 2.1's Gymnasium step, in rounds
# (benches/python/bench.py): Miniworld's venv (benches/miniworld/setup.sh) gets the pinned test
# packages and this checkout's package (`pip install ./python`), vsn is built in release.
# Usage: benches/python/run.sh [--rounds N (3)] [--num-envs N (16)] [--json OUT.json]
set -euo pipefail
cd "$(dirname "$0")/../.."
venv=$(bash benches/miniworld/setup.sh)
export PATH="$(cd "$venv" && pwd)/bin:$PATH" # the build backend runs `maturin` from the venv
"$venv/bin/pip" install -q -r python/requirements-test.txt
"$venv/bin/pip" install -q --no-build-isolation --no-deps --force-reinstall ./python
cargo build --release --quiet
target=${CARGO_TARGET_DIR:-target}
exec "$venv/bin/python" benches/python/bench.py --vsn "$target/release/vsn" "$@"
