#!/usr/bin/env bash
# The Python package's tests: a virtual environment under the cargo target directory with the
# pinned PyPI packages of python/requirements-test.txt, the package built from python/ and
# installed by `pip install ./python` (maturin, release build, sharing the target directory),
# then pytest on python/tests against the `vsn` CLI that `cargo test --release` built.
set -euo pipefail
cd "$(dirname "$0")/.."
target="${CARGO_TARGET_DIR:-$PWD/target}"
venv="$target/python-package-venv"
py="$venv/bin/python"
pip=("$py" -m pip --quiet --disable-pip-version-check)
[ -x "$py" ] || python3 -m venv "$venv"
export PATH="$venv/bin:$PATH" # the build backend runs `maturin` from the venv
"${pip[@]}" install -r python/requirements-test.txt
# --no-build-isolation: maturin comes from the venv (pinned), not a fresh download per build.
CARGO_TARGET_DIR="$target" "${pip[@]}" install --no-build-isolation --no-deps --force-reinstall ./python
VSN_BIN="${VSN_BIN:-$target/release/vsn}" "$py" -m pytest -q -p no:cacheprovider python/tests
