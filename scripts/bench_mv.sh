#!/usr/bin/env bash
# The L_mv ablation (issue 5, the paper's Table "Ablation": Chamfer 1.63 -> 0.37 on scan24) on a
# scene with a GT mesh: the same training without and with the multi-view photometric loss, each
# meshed by TSDF fusion and scored against the GT mesh (Chamfer, F1) and on the clean test views
# (PSNR/SSIM), and by the multi-view depth consistency of the model (mvgsr-eval consistency: the
# forward-backward reprojection error between training views and their neighbours, which is what
# a scene without a GT mesh such as DTU scan24 can be scored by). A headless screenshot of each
# mesh lands in <out>/<variant>/mesh_view.png. Prints one line per run.
# Usage: scripts/bench_mv.sh [scene-source=data/sample] [iterations=7000] [out=runs/bench_mv]
#        MVGSR_IMPORT_FLAGS (e.g. "--downscale 2"), MVGSR_MESH_FLAGS (default "--voxel 0.004").
set -euo pipefail
cd "$(dirname "$0")/.."
[[ -n "${MVGSR_SKIP_BUILD:-}" ]] || ./scripts/build.sh --build-only-deps
BIN=${MVGSR_BUILD_DIR:-build}/bin
SRC=${1:-data/sample}
ITERS=${2:-7000}
OUT=${3:-runs/bench_mv}
rm -rf "$OUT"
"$BIN/mvgsr-import" "$SRC" -o "$OUT/base" ${MVGSR_IMPORT_FLAGS:-} -q
half=$((ITERS / 2))
for variant in no_mv mv; do
  cp -r "$OUT/base" "$OUT/$variant"
  weight=0.2
  [[ $variant == no_mv ]] && weight=0
  start=$(date +%s%N)
  "$BIN/mvgsr-train" "$OUT/$variant" --iterations "$ITERS" -q --loss.mv "$weight" \
      --loss.mv-from "$half" --loss.normal-from "$half" --densify.until "$half"
  echo $(( ($(date +%s%N) - start) / 1000000 )) > "$OUT/$variant/train_ms"
  "$BIN/mvgsr-mesh" "$OUT/$variant" -q ${MVGSR_MESH_FLAGS:---voxel 0.004}
  if [[ -f "$OUT/$variant/scene/gt/mesh.ply" ]]; then
    "$BIN/mvgsr-eval" geometry "$OUT/$variant" --mesh "$OUT/$variant/mesh/mesh.ply" -q
  fi
  "$BIN/mvgsr-eval" consistency "$OUT/$variant" -q
  "$BIN/mvgsr-view" "$OUT/$variant" --headless --mesh --mesh-grey --no-splats --view 0 \
      --screenshot "$OUT/$variant/mesh_view.png" -q
  "$BIN/mvgsr-render" "$OUT/$variant" --views test -q
  "$BIN/mvgsr-eval" images "$OUT/$variant" -q
done
/usr/bin/python3 - "$OUT" <<'EOF'
import json, os, sys
out = sys.argv[1]
for v in ("no_mv", "mv"):
    gp = os.path.join(out, v, "eval", "geometry.json")
    e = json.load(open(os.path.join(out, v, "eval", "images.json")))
    c = json.load(open(os.path.join(out, v, "eval", "consistency.json")))
    m = json.load(open(os.path.join(out, v, "train", "manifest.json")))
    ms = int(open(os.path.join(out, v, "train_ms")).read())
    geo = "no GT mesh"
    if os.path.exists(gp):
        g = json.load(open(gp))
        geo = (f"Chamfer {g['chamfer']:.5f} (acc {g['accuracy']:.5f}, comp {g['completeness']:.5f}) "
               f"F1@{g['f1_threshold']} {g['f1']:.3f}")
    print(f"{v:6s} {geo} | reprojection median {c['median_error_px']:.3f} px, "
          f"{100 * c['within_1px']:.1f} % < 1 px | test PSNR {e['mean_psnr']:.2f} dB "
          f"SSIM {e['mean_ssim']:.4f} | depth err {e.get('mean_depth_abs_error', float('nan')):.5f} "
          f"normal err {e.get('mean_normal_angle_deg', float('nan')):.2f} deg "
          f"| Gaussians {m['summary']['gaussians']} | train {ms / 1000:.1f} s")
EOF
