#!/usr/bin/env bash
# Sparse (visibility-masked) vs dense Adam on the data/ sample: test PSNR/SSIM, Gaussians, time.
# Usage: scripts/bench_adam.sh [iterations=3000] [out=runs/bench_adam]
# MVGSR_SKIP_BUILD=1 uses an existing build; MVGSR_BUILD_DIR picks it (default build).
set -euo pipefail
cd "$(dirname "$0")/.."
[[ -n "${MVGSR_SKIP_BUILD:-}" ]] || ./scripts/build.sh
BIN=${MVGSR_BUILD_DIR:-build}/bin
ITERS=${1:-3000}
OUT=${2:-runs/bench_adam}
rm -rf "$OUT"
"$BIN/mvgsr-import" data/sample -o "$OUT/sparse" -q
cp -r "$OUT/sparse" "$OUT/dense"
for mode in sparse dense; do
  start=$(date +%s%N)
  "$BIN/mvgsr-train" "$OUT/$mode" --iterations "$ITERS" --masks none --$mode-adam -q \
      --densify.until $((ITERS / 2)) --loss.normal-from $((ITERS / 2))
  echo $(( ($(date +%s%N) - start) / 1000000 )) > "$OUT/$mode/train_ms"
  "$BIN/mvgsr-render" "$OUT/$mode" --views test -q
  "$BIN/mvgsr-eval" images "$OUT/$mode" -q
done
/usr/bin/python3 - "$OUT" <<'PY'
import json, os, sys
out = sys.argv[1]
for name in ("sparse", "dense"):
    e = json.load(open(os.path.join(out, name, "eval", "images.json")))
    m = json.load(open(os.path.join(out, name, "train", "manifest.json")))
    ms = int(open(os.path.join(out, name, "train_ms")).read())
    print(f"{name:6s} Adam  test PSNR {e['mean_psnr']:6.2f} dB  SSIM {e['mean_ssim']:.4f}  "
          f"Gaussians {m['summary']['gaussians']:7d}  train {ms / 1000:6.1f} s")
PY
