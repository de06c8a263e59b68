#!/usr/bin/env bash
# The sizes measurement of docs/SIZES.md: `arlight render` from an 8192x4096 map (the shipped
# courtyard tiled 8x8 by tile_map.py) at three output sizes, and the shipped map for comparison.
# Prints one markdown table row per run: wall time, GPU time, equirect->cube, peak resident memory.
#
# usage: docs/sizes/measure.sh [ARLIGHT_BINARY]   (default target/release/arlight; an older build
#        gives the numbers before a change)
set -euo pipefail
bin=${1:-target/release/arlight}
dir=$(mktemp -d)
trap 'rm -rf "$dir"' EXIT
python3 "$(dirname "$0")/tile_map.py" renderer/assets/courtyard.hdr "$dir/courtyard8k.hdr" 8
echo "| map | output | cube faces | map on load | wall s | GPU ms | equirect→cube ms | peak resident MiB |"
echo "|---|---|---|---|---|---|---|---|"
run() {
  local env=$1 label=$2 w=$3 h=$4
  local args=(render --width "$w" --height "$h" --out "$dir/out.png")
  [ -n "$env" ] && args+=(--env "$env")
  /usr/bin/time -v "$bin" "${args[@]}" > "$dir/log" 2> "$dir/time"
  local faces map wall gpu cube rss
  faces=$(sed -n 's/^sizes: \([0-9]*\)² cube faces.*/\1²/p' "$dir/log")
  map=$(sed -n 's/^sizes: .*; map \(.*\)$/\1/p' "$dir/log")
  wall=$(sed -n 's/^wrote .* in \([0-9.]*\) s$/\1/p' "$dir/log")
  gpu=$(awk '/total GPU/ {print $3}' "$dir/log")
  cube=$(awk '/equirect→cube/ {print $2}' "$dir/log")
  rss=$(awk '/Maximum resident/ {printf "%.0f", $6 / 1024}' "$dir/time")
  echo "| $label | ${w}x${h} | $faces | $map | $wall | $gpu | $cube | $rss |"
}
run "$dir/courtyard8k.hdr" "8192x4096" 320 180
run "$dir/courtyard8k.hdr" "8192x4096" 640 360
run "$dir/courtyard8k.hdr" "8192x4096" 1280 720
run "" "1024x512 (shipped)" 1280 720
