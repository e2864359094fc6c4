#!/usr/bin/env bash
# MV-Prune policies measured side by side (issue 6, REFERENCE.md item 8): the same robustified
# scene and seed trained with --mv-prune off | reset | retain, with the masks given by
# MVGSR_PRUNE_MASKS (default distractor-gt, so the comparison isolates pruning), evaluated on the
# clean test views. Prints model size, test PSNR/SSIM and time per policy.
# Usage: scripts/bench_prune.sh [scene-source=data/sample] [iterations=7000] [rate=1.0] [out=runs/bench_prune]
set -euo pipefail
cd "$(dirname "$0")/.."
[[ -n "${MVGSR_SKIP_BUILD:-}" ]] || ./scripts/build.sh --build-only-deps
BIN=${MVGSR_BUILD_DIR:-build}/bin
SRC=${1:-data/sample}
ITERS=${2:-7000}
RATE=${3:-1.0}
OUT=${4:-runs/bench_prune}
MASKS=${MVGSR_PRUNE_MASKS:-distractor-gt}
rm -rf "$OUT"
"$BIN/mvgsr-import" "$SRC" -o "$OUT/clean" ${MVGSR_IMPORT_FLAGS:-} -q
"$BIN/mvgsr-robustify" "$OUT/clean" -o "$OUT/base" --rate "$RATE" --seed 1 -q
half=$((ITERS / 2))
for policy in off reset retain; do
  cp -r "$OUT/base" "$OUT/$policy"
  start=$(date +%s%N)
  "$BIN/mvgsr-train" "$OUT/$policy" --iterations "$ITERS" -q --masks "$MASKS" --mv-prune "$policy" \
      --loss.mv-from "$half" --loss.normal-from "$half" --densify.until "$half" \
      --mv-prune.from $((half / 3)) --mv-prune.every $((half / 3))
  echo $(( ($(date +%s%N) - start) / 1000000 )) > "$OUT/$policy/train_ms"
  "$BIN/mvgsr-render" "$OUT/$policy" --views test -q
  "$BIN/mvgsr-eval" images "$OUT/$policy" -q
done
/usr/bin/python3 - "$OUT" <<'EOF'
import json, os, sys
out = sys.argv[1]
for p in ("off", "reset", "retain"):
    e = json.load(open(os.path.join(out, p, "eval", "images.json")))
    m = json.load(open(os.path.join(out, p, "train", "manifest.json")))
    ms = int(open(os.path.join(out, p, "train_ms")).read())
    print(f"mv-prune {p:6s} Gaussians {m['summary']['gaussians']:7d} | test PSNR {e['mean_psnr']:.2f} dB "
          f"SSIM {e['mean_ssim']:.4f} | train {ms / 1000:.1f} s")
EOF
