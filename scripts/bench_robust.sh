#!/usr/bin/env bash
# The DTU-Robust-style table of issue 6 on a scene with a GT mesh (default data/sample): for each
# distractor rate, mvgsr-robustify (seed 1) and four trainings through `mvgsr run`:
#   (a) no masks, (b) MVGSR masks (coarse -> Mask_mv -> Mask_sam), (c) GT distractor masks,
#   (d) clean photos (once). Prints Mask_mv / Mask_empty / Mask_res / Mask_sam precision, recall, IoU (pooled over pixels),
# test PSNR/SSIM and mesh Chamfer of (a)-(d), and the Gaussian count of (b); (b) again with
# MV-Prune off (`--mv-prune off`: the same coarse model and masks, reused by the pipeline's stage
# keys) gives its model size, PSNR and Chamfer without MV-Prune.
# Usage: scripts/bench_robust.sh [iterations=3000] [coarse=1500] [rates="0.3 0.5 0.8 1.0"]
#        [out=runs/bench_robust] [source=data/sample]
# MVGSR_SKIP_BUILD=1 uses an existing build; MVGSR_BUILD_DIR picks it (default build).
set -euo pipefail
cd "$(dirname "$0")/.."
[[ -n "${MVGSR_SKIP_BUILD:-}" ]] || ./scripts/build.sh --build-only-deps
BIN=${MVGSR_BUILD_DIR:-build}/bin
ITERS=${1:-3000}
COARSE=${2:-1500}
RATES=${3:-"0.3 0.5 0.8 1.0"}
OUT=${4:-runs/bench_robust}
SRC=${5:-data/sample}
rm -rf "$OUT"
"$BIN/mvgsr-import" "$SRC" -o "$OUT/clean" -q
run() {  # dir masks [extra options]
  "$BIN/mvgsr" run "$1" --iterations "$ITERS" --coarse-iterations "$COARSE" --masks "$2" \
      --no-report -q "${@:3}"
}
run "$OUT/clean" none
for r in $RATES; do
  "$BIN/mvgsr-robustify" "$OUT/clean" -o "$OUT/r$r/base" --rate "$r" --seed 1 -q
  for m in none mvgsr gt; do
    cp -r "$OUT/r$r/base" "$OUT/r$r/$m"
    rm -rf "$OUT/r$r/$m"/{train,coarse,masks,mesh,eval,pipeline.json}
    run "$OUT/r$r/$m" "$m"
  done
  # (b) without MV-Prune: the coarse and mask stages are (b)'s and are skipped by their keys.
  cp -a "$OUT/r$r/mvgsr" "$OUT/r$r/mvgsr_nomvp"  # -a: the scene's mtime is in the stage keys
  rm -rf "$OUT/r$r/mvgsr_nomvp"/{train,mesh,eval}
  run "$OUT/r$r/mvgsr_nomvp" mvgsr --mv-prune off
done
/usr/bin/python3 - "$OUT" "$RATES" <<'PY'
import json, os, sys
out, rates = sys.argv[1], sys.argv[2].split()
def ev(d):
    e = json.load(open(os.path.join(d, "eval", "images.json")))
    g = json.load(open(os.path.join(d, "eval", "geometry.json")))
    m = json.load(open(os.path.join(d, "train", "manifest.json")))
    return e["mean_psnr"], e["mean_ssim"], g["chamfer"], m["summary"]["gaussians"]
d = ev(os.path.join(out, "clean"))
print("| rate | Mask_mv P / R / IoU | Mask_empty P / R / IoU | Mask_res P / R / IoU | Mask_sam P / R / IoU | PSNR (a) none | (b) MVGSR | (c) GT | (d) clean "
      "| Chamfer (a) | (b) | (c) | (d) | Gaussians (b) | (b) without MV-Prune: PSNR / Chamfer / Gaussians |")
print("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
for r in rates:
    a, b, c, n = (ev(os.path.join(out, f"r{r}", m)) for m in ("none", "mvgsr", "gt", "mvgsr_nomvp"))
    mm = json.load(open(os.path.join(out, f"r{r}", "mvgsr", "masks", "metrics.json")))["pooled"]
    f = lambda k: f"{mm[k]['precision']:.3f} / {mm[k]['recall']:.3f} / {mm[k]['iou']:.3f}" if mm.get(k) and mm[k]['precision'] is not None else "-"
    print(f"| {r} | {f('mv')} | {f('empty')} | {f('res')} | {f('sam')} | {a[0]:.2f} | {b[0]:.2f} | {c[0]:.2f} | {d[0]:.2f} "
          f"| {a[2]:.5f} | {b[2]:.5f} | {c[2]:.5f} | {d[2]:.5f} | {b[3]} | {n[0]:.2f} / {n[2]:.5f} / {n[3]} |")
PY
