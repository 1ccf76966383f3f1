#!/usr/bin/env bash
# Screenshot of a `vsn report` page in headless Chromium (docs/report.png): two random-agent
# runs on paper-s3, the page checked for images that did not load (the page's own
# data-broken-images count, read back with --dump-dom). Chromium from Debian's packages.
#   usage: tools/report_screenshot.sh [OUT.png]
set -euo pipefail
cd "$(dirname "$0")/.."
out=${1:-docs/report.png}
command -v chromium >/dev/null || { apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null; }
cargo build --release
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
for seed in 1 2; do
  target/release/vsn record --testset paper-s3 --seed $seed --no-observe --out "$work/paper-s3-seed$seed" >/dev/null
done
target/release/vsn report "$work/paper-s3-seed1" "$work/paper-s3-seed2" --trajectories 3 --out "$work/report"
page="file://$work/report/index.html"
chrome=(chromium --headless --no-sandbox --disable-gpu --hide-scrollbars)
broken=$("${chrome[@]}" --dump-dom "$page" 2>/dev/null | grep -o 'data-broken-images="[0-9]*"' || true)
[ "$broken" = 'data-broken-images="0"' ] || { echo "report_screenshot: images did not load ($broken)" >&2; exit 1; }
"${chrome[@]}" --window-size=1200,2000 --screenshot="$out" "$page" 2>/dev/null
echo "wrote $out (all images loaded)"
