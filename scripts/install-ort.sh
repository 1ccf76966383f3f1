#!/usr/bin/env bash
# Installs ONNX Runtime's shared library from the PyPI `onnxruntime` wheel (only that package,
# none of its Python dependencies) and prints the library's path. Nothing else is downloaded.
#   VSN_ORT_DIR   where to install (default: ~/.cache/vsn/onnxruntime-$VERSION)
set -euo pipefail
version=1.31.1
dir="${VSN_ORT_DIR:-$HOME/.cache/vsn/onnxruntime-$version}"
find_lib() { ls "$dir"/onnxruntime/capi/libonnxruntime.so.* 2>/dev/null | head -n 1; }
lib=$(find_lib || true)
if [ -z "$lib" ]; then
  python3 -m pip install --quiet --disable-pip-version-check --no-deps --no-compile --target "$dir" "onnxruntime==$version" >&2
  lib=$(find_lib || true)
fi
if [ -z "$lib" ]; then
  echo "install-ort: no libonnxruntime.so.* under $dir after installing onnxruntime==$version" >&2
  exit 1
fi
echo "$lib"
