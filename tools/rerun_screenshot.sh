#!/usr/bin/env bash
# Screenshot of a vsn run in the Rerun viewer (docs/rerun-viewer.png), headless: Xvfb and Mesa's
# software Vulkan (lavapipe) from Debian's packages, the viewer from PyPI's rerun-sdk (the same
# 0.36.3 as the crates vsn writes with) in target/rerun-venv.
#   usage: tools/rerun_screenshot.sh [OUT.png]   (builds vsn with its default features, which include the Rerun export)
set -euo pipefail
cd "$(dirname "$0")/.."
out=${1:-docs/rerun-viewer.png}
if ! command -v Xvfb >/dev/null || ! command -v xdotool >/dev/null || ! [ -e /usr/share/vulkan/icd.d/lvp_icd.x86_64.json ]; then
  apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq xvfb xdotool mesa-vulkan-drivers libvulkan1 >/dev/null
fi
venv=target/rerun-venv
[ -x $venv/bin/rerun ] || { python3 -m venv $venv && $venv/bin/pip install -q rerun-sdk==0.36.3; }
$venv/bin/rerun analytics disable >/dev/null 2>&1 || true
cargo build --release
work=$(mktemp -d)
trap 'kill $xvfb 2>/dev/null || true; rm -rf "$work"' EXIT
target/release/vsn record --testset paper-s3 --seed 3 --episodes 2 --observe 80x60 --images --out "$work/run" >/dev/null
target/release/vsn export rerun "$work/run" --out "$work/run.rrd"
Xvfb :97 -screen 0 1600x1000x24+32 >/dev/null 2>&1 & xvfb=$!
sleep 2
DISPLAY=:97 xdotool mousemove 1599 999 # keep hover tooltips out of the picture
# The viewer writes the screenshot itself (its own offscreen frame), then quits; it may panic
# while quitting, after the file is written (rerun 0.36.3), so only the file is checked.
DISPLAY=:97 XDG_RUNTIME_DIR="$work" timeout 180 $venv/bin/rerun "$work/run.rrd" --renderer vulkan \
  --window-size 1600x1000 --screenshot-to "$work/shot.png" >"$work/viewer.log" 2>&1 || true
[ -s "$work/shot.png" ] || { cat "$work/viewer.log" >&2; exit 1; }
# The viewer renders at 2x scale; halve it when ImageMagick is there.
if command -v convert >/dev/null; then convert "$work/shot.png" -resize 50% "$out"; else cp "$work/shot.png" "$out"; fi
echo "wrote $out"
