#!/usr/bin/env bash
# The demo: builds mvgsr, then runs the whole MVGSR pipeline (`mvgsr run`) on the committed sample
# (data/sample) with DTU-Robust distractors painted on every training view:
#   import -> robustify (rate 1.0) -> mvgsr run: coarse training -> distractor masks (Mask_mv ->
#   Mask_sam) -> training with those masks, L_mv and MV-Prune -> TSDF mesh -> PSNR/SSIM on the
#   clean test views, Chamfer/F1 against the sample's GT mesh -> report/report.html.
# Output: runs/demo/robust. Usage: scripts/demo.sh [output-root] [iterations] [coarse-iterations]
set -euo pipefail
cd "$(dirname "$0")/.."
./scripts/build.sh --build-only-deps
BIN=${MVGSR_BUILD_DIR:-build}/bin
OUT=${1:-runs/demo}
ITERS=${2:-3000}
COARSE=${3:-1500}
rm -rf "$OUT"
start=$(date +%s)
"$BIN/mvgsr-import" data/sample -o "$OUT/clean"
"$BIN/mvgsr-robustify" "$OUT/clean" -o "$OUT/robust" --rate 1.0 --seed 1
web/scripts/build.sh  # the page mvgsr-report embeds (npm ci + esbuild, once)
"$BIN/mvgsr" run "$OUT/robust" --iterations "$ITERS" --coarse-iterations "$COARSE"
echo "demo finished in $(( $(date +%s) - start )) s"
echo "  masks:   $OUT/robust/masks/overlay/ (metrics.json: IoU against the injected distractors)"
echo "  model:   $OUT/robust/train/point_cloud.ply"
echo "  mesh:    $OUT/robust/mesh/mesh.ply"
echo "  metrics: $OUT/robust/eval/images.csv, eval/geometry.json"
echo "  report:  $OUT/robust/report/report.html"
echo "  viewer:  $BIN/mvgsr-view $OUT/robust   (window; --headless --screenshot shot.png without a display)"
