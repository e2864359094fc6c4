#!/usr/bin/env bash
# Masked training, measured three ways on the same scene and seed (issue 4):
#   clean     — trained on the clean photos
#   masked    — trained on robustified photos (DTU-Robust shapes) with the GT distractor masks
#   unmasked  — trained on the robustified photos without masks
#   coverage  — trained on the clean photos with the same GT masks: what masking alone costs (the
#               masked pixels' lost supervision), apart from any distractor leaking past the masks
# and evaluated on the same clean test views. Prints one table line per run and a summary.
# Usage: scripts/bench_masks.sh [scene-source=data/sample] [iterations=3000] [rate=1.0] [out=runs/bench_masks]
#        extra import flags via MVGSR_IMPORT_FLAGS (e.g. "--downscale 2").
set -euo pipefail
cd "$(dirname "$0")/.."
[[ -n "${MVGSR_SKIP_BUILD:-}" ]] || ./scripts/build.sh --build-only-deps
BIN=${MVGSR_BUILD_DIR:-build}/bin
SRC=${1:-data/sample}
ITERS=${2:-3000}
RATE=${3:-1.0}
OUT=${4:-runs/bench_masks}
rm -rf "$OUT"
"$BIN/mvgsr-import" "$SRC" -o "$OUT/clean" ${MVGSR_IMPORT_FLAGS:-} -q
"$BIN/mvgsr-robustify" "$OUT/clean" -o "$OUT/robust" --rate "$RATE" --seed 1 -q
cp -r "$OUT/robust" "$OUT/unmasked"
# Clean photos, the robust scene's GT masks (scene.json differs only in the mask flags).
cp -r "$OUT/clean" "$OUT/coverage"
cp "$OUT/robust/scene/scene.json" "$OUT/coverage/scene/scene.json"
mkdir -p "$OUT/coverage/scene/masks"
cp -r "$OUT/robust/scene/masks/distractor_gt" "$OUT/coverage/scene/masks/"
train() {  # run-dir masks
  local start
  start=$(date +%s%N)
  "$BIN/mvgsr-train" "$1" --iterations "$ITERS" --masks "$2" -q \
      --densify.until $((ITERS / 2)) --loss.normal-from $((ITERS / 2))
  "$BIN/mvgsr-render" "$1" --views test -q
  "$BIN/mvgsr-eval" images "$1" -q
  echo $(( ($(date +%s%N) - start) / 1000000 )) > "$1/train_ms"
}
train "$OUT/clean" none
train "$OUT/robust" distractor-gt
train "$OUT/unmasked" none
train "$OUT/coverage" distractor-gt
/usr/bin/python3 - "$OUT" <<'EOF'
import json, sys, os
out = sys.argv[1]
rows = {}
for name, label in (("clean", "clean photos"), ("robust", "robust + GT masks"),
                    ("unmasked", "robust, no masks"), ("coverage", "clean + GT masks")):
    e = json.load(open(os.path.join(out, name, "eval", "images.json")))
    m = json.load(open(os.path.join(out, name, "train", "manifest.json")))
    rows[name] = e["mean_psnr"]
    ms = int(open(os.path.join(out, name, "train_ms")).read())
    print(f"{label:20s} test PSNR {e['mean_psnr']:6.2f} dB  SSIM {e['mean_ssim']:.4f}  "
          f"Gaussians {m['summary']['gaussians']:7d}  train+render+eval {ms / 1000:6.1f} s")
print(f"masked - clean   {rows['robust'] - rows['clean']:+.2f} dB (target within 0.5 dB)")
print(f"masked - unmasked {rows['robust'] - rows['unmasked']:+.2f} dB (target clearly above)")
print(f"of masked - clean: {rows['coverage'] - rows['clean']:+.2f} dB from the masked pixels' lost "
      f"supervision (clean + GT masks), {rows['robust'] - rows['coverage']:+.2f} dB from the "
      f"distractors themselves")
EOF
