#!/usr/bin/env bash
# Installs what running Miniworld 2.1 headless needs: Mesa's EGL/llvmpipe (Debian packages) and a
# virtual environment with miniworld==2.1.0 and Pillow (PyPI) at $VSN_MINIWORLD_VENV (default
# target/miniworld-venv), then prints the venv's path. Used by run.sh and benches/python/run.sh.
set -euo pipefail
cd "$(dirname "$0")/../.."
venv=${VSN_MINIWORLD_VENV:-target/miniworld-venv}
need=()
for pkg in libegl1 libegl-mesa0 libgl1-mesa-dri libglu1-mesa; do
  dpkg -s "$pkg" >/dev/null 2>&1 || need+=("$pkg")
done
if [ ${#need[@]} -gt 0 ]; then
  apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "${need[@]}" >/dev/null
fi
if [ ! -x "$venv/bin/python" ]; then
  python3 -m venv "$venv"
  "$venv/bin/pip" install -q "miniworld==2.1.0" "pillow>=10" >&2
fi
echo "$venv"
