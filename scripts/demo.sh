#!/usr/bin/env bash
# The demo: builds mvgsr, then runs the pipeline end to end on the committed sample (data/sample):
#   import -> robustify (DTU-Robust shapes on half the training views) -> train with the
#   distractor masks -> render the test views -> evaluate PSNR/SSIM on the clean test views
#   -> mvgsr-report (report/report.html: splats, metrics, curves, masks; opens from file://).
# The distractor masks are the injected GT here; MVGSR's own mask stage replaces them when it lands.
# Output: runs/demo/. Usage: scripts/demo.sh [output-root] [iterations]
set -euo pipefail
cd "$(dirname "$0")/.."
./scripts/build.sh --build-only-deps
BIN=${MVGSR_BUILD_DIR:-build}/bin
OUT=${1:-runs/demo}
ITERS=${2:-2000}
rm -rf "$OUT"
start=$(date +%s)
"$BIN/mvgsr-import" data/sample -o "$OUT/clean"
"$BIN/mvgsr-robustify" "$OUT/clean" -o "$OUT/robust" --rate 0.5 --seed 1
"$BIN/mvgsr-train" "$OUT/robust" --iterations "$ITERS" --masks distractor-gt \
    --densify.until $((ITERS / 2)) --loss.normal-from $((ITERS / 2))
"$BIN/mvgsr-render" "$OUT/robust" --views test
"$BIN/mvgsr-eval" images "$OUT/robust"
web/scripts/build.sh  # the page mvgsr-report embeds (npm ci + esbuild, once)
"$BIN/mvgsr-report" "$OUT/robust"
echo "demo finished in $(( $(date +%s) - start )) s"
echo "  model:   $OUT/robust/train/point_cloud.ply"
echo "  renders: $OUT/robust/render/test/"
echo "  metrics: $OUT/robust/eval/images.csv"
echo "  report:  $OUT/robust/report/report.html"
