#!/usr/bin/env bash
# The peer measurement of docs/PHOTOMETRIC.md: Hugin's own renderer, nona, stitches the durlach
# photos through each project's geometry and photometric model (the one `arlight capture` applies
# on the GPU), and the same comparison as `arlight capture` measures (a) the capture against nona's
# linear render and (b) nona's renders and the capture against the author's stitch. Needs Debian's hugin-tools (nona
# 2022.0.0; not a CI dependency).
#
# usage: docs/photometric/nona_peer.sh [ARLIGHT_BINARY] [FACE_SIZE]
#        (default target/release/arlight, 128)
set -euo pipefail
bin=$(realpath "${1:-target/release/arlight}")
size=${2:-128}
data=$(realpath "$(dirname "$0")/../../../shared/data/camera/durlach")
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
a="$data/hugin_A_commit7cbe306_roll180.pto"
stitch="$data/stitched_equirect_2048x1024.jpg"
ln -s "$data"/*.JPG "$tmp/"
echo "== the author's stitch against itself, resampled into ${size}² faces (the comparison's floor)"
"$bin" stitch-compare --size "$size" --candidate "$stitch" --reference "$stitch" | tail -n 1
for project in hugin_B_commitf1242cf_upright hugin_A_commit7cbe306_roll180; do
  # The photos are 640x480, the project describes the 2560x1920 originals: a quarter of every size
  # and shift in pixels (w, h, d, e, Vx, Vy; a `=N` link stays), the canvas 2048x1024 uncropped.
  awk '
    /^p / { e = ""; for (i = 1; i <= NF; i++) if ($i ~ /^E[-0-9.]/) e = $i
            print "p f2 w2048 h1024 v360 " e " R0 n\"PNG\""; next }
    /^i / { for (i = 1; i <= NF; i++) {
              if ($i ~ /^w[0-9]/) $i = "w640"
              else if ($i ~ /^h[0-9]/) $i = "h480"
              else if (match($i, /^(d|e|Vx|Vy)-?[0-9]/)) {
                k = ($i ~ /^V/) ? substr($i, 1, 2) : substr($i, 1, 1)
                $i = k sprintf("%.17g", substr($i, length(k) + 1) / 4)
              }
            }
            print; next }
    { print }' "$data/$project.pto" > "$tmp/$project.pto"
  (cd "$tmp" && nona -m EXR -r hdr -o "$tmp/hdr" "$project.pto" >/dev/null &&
    nona -m PNG -r ldr -o "$tmp/ldr" "$project.pto" >/dev/null)
  poses="$data/$project.pto"
  echo "==== $project, ${size}² faces"
  echo "== the capture against nona's linear render (HDR, weighted blend) of the same project"
  "$bin" capture --size "$size" --frames "$data" --poses "$poses" --reference "$tmp/hdr.exr" \
    --out "$tmp/c.exr" | tail -n 1
  echo "== the capture against the author's stitch"
  "$bin" capture --size "$size" --frames "$data" --poses "$poses" --reference "$stitch" \
    --reference-pto "$a" --out "$tmp/c.exr" | tail -n 1
  echo "== nona's linear render against the author's stitch"
  "$bin" stitch-compare --size "$size" --candidate "$tmp/hdr.exr" --reference "$stitch" \
    --reference-pto "$a" | tail -n 1
  echo "== nona's 8-bit hard-seam stitch against the author's stitch"
  "$bin" stitch-compare --size "$size" --candidate "$tmp/ldr.png" --candidate-pto "$poses" \
    --reference "$stitch" --reference-pto "$a" | tail -n 1
done
