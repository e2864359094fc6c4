#!/usr/bin/env bash
# The demo: builds mvgsr, then runs the pipeline end to end on the committed sample (data/sample):
# import -> robustify (DTU-Robust shapes, rate 0.5). Later stages join as they land.
# Output: runs/demo/{clean,robust}. Usage: scripts/demo.sh [output-root]
set -euo pipefail
cd "$(dirname "$0")/.."
./scripts/build.sh --build-only-deps
BIN=${MVGSR_BUILD_DIR:-build}/bin
OUT=${1:-runs/demo}
rm -rf "$OUT"
start=$(date +%s)
"$BIN/mvgsr-import" data/sample -o "$OUT/clean"
"$BIN/mvgsr-robustify" "$OUT/clean" -o "$OUT/robust" --rate 0.5 --seed 1
echo "demo finished in $(( $(date +%s) - start )) s; run dirs: $OUT/clean $OUT/robust"
