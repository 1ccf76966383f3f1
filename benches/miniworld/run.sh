#!/usr/bin/env bash
# Side by side with Miniworld 2.1 (the simulator a user would otherwise pick), on this machine,
# in one invocation: installs Mesa's EGL/llvmpipe (Debian packages) and Miniworld 2.1 (PyPI)
# into a virtual environment under target/ (setup.sh), builds vsn in release, then
#   1. steps MiniWorld-MazeS3Fast-v0 with random actions at 80x60 and 224x224 and runs
#      `vsn bench`, in rounds (Miniworld then vsn, back to back), printing steps per CPU-second,
#      each round's ratios and the medians;
#   2. renders the same poses of paper-s3 mazes in Miniworld (a scene built from the maze's
#      layout) and in vsn, with vsn's procedural textures and with Miniworld's own, and prints
#      the mean absolute pixel difference, writing a side-by-side picture.
#   3. with --houses, only the indoor comparison: MiniWorld-RoomObjects-v0 (a room with meshes)
#      at 224x224 against `vsn house bench` (an indoor env step with a 224x224 frame), in rounds.
# Usage: benches/miniworld/run.sh [--rounds N (3)] [--json OUT.json] [--picture OUT.png] [--houses]
set -euo pipefail
cd "$(dirname "$0")/../.."
venv=$(bash benches/miniworld/setup.sh)
cargo build --release --quiet
exec "$venv/bin/python" benches/miniworld/side_by_side.py --vsn "${CARGO_TARGET_DIR:-target}/release/vsn" "$@"
