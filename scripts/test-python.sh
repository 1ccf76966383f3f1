#!/usr/bin/env bash
# The Python package's tests, on the wheel a user would install:
# 1. a build venv under the cargo target directory gets maturin (pinned in python/requirements-test.txt);
# 2. `maturin build --release` makes the abi3 wheel of python/, sharing the target directory (so the
#    vsn library is the one `cargo test --release` built; only pyo3, numpy and the extension compile);
# 3. a test venv that only ever receives wheels gets the pinned test packages and that wheel, and
#    pytest runs there with every Rust toolchain directory taken off PATH, against the `vsn` CLI
#    that `cargo test --release` built (VSN_BIN).
set -euo pipefail
cd "$(dirname "$0")/.."
target="${CARGO_TARGET_DIR:-$PWD/target}"
build_venv="$target/python-build-venv"
test_venv="$target/python-wheel-venv"
wheels="$target/wheels"
quiet=(--quiet --disable-pip-version-check)

[ -x "$build_venv/bin/python" ] || python3 -m venv "$build_venv"
maturin_pin=$(grep -E '^maturin==' python/requirements-test.txt)
echo "test-python.sh: pip install $maturin_pin into $build_venv"
"$build_venv/bin/python" -m pip "${quiet[@]}" install "$maturin_pin"

echo "test-python.sh: maturin build --release (abi3 wheel) into $wheels"
rm -rf "$wheels"
CARGO_TARGET_DIR="$target" "$build_venv/bin/maturin" build --release --locked --quiet \
  -m python/Cargo.toml --out "$wheels"
wheel=$(ls "$wheels"/vsn-*.whl)

# Every directory holding cargo or rustc leaves PATH: the wheel must install and work without them.
no_rust_path=""
IFS=: read -ra dirs <<<"$PATH"
for d in "${dirs[@]}"; do
  [ -x "$d/cargo" ] || [ -x "$d/rustc" ] || no_rust_path="${no_rust_path:+$no_rust_path:}$d"
done
[ -x "$test_venv/bin/python" ] || python3 -m venv "$test_venv"
echo "test-python.sh: pip install python/requirements-test.txt and $(basename "$wheel") into $test_venv (no Rust toolchain on PATH)"
PATH="$no_rust_path" "$test_venv/bin/python" -m pip "${quiet[@]}" install -r python/requirements-test.txt
PATH="$no_rust_path" "$test_venv/bin/python" -m pip "${quiet[@]}" install --no-deps --force-reinstall --only-binary :all: "$wheel"
if PATH="$no_rust_path" command -v cargo >/dev/null; then
  echo "test-python.sh: cargo is still on PATH" >&2
  exit 1
fi
echo "test-python.sh: pytest python/tests"
PATH="$no_rust_path" VSN_BIN="${VSN_BIN:-$target/release/vsn}" \
  "$test_venv/bin/python" -m pytest -q -p no:cacheprovider python/tests
