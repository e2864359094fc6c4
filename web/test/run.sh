#!/usr/bin/env bash
# The web tests (scripts/test.sh runs this after ctest): builds web/dist, makes a small run with
# the real binaries on data/sample (import → robustify → train 600 its → render → eval → mesh .glb
# from the GT mesh → .splat → mvgsr-report; plus run_sh: that model with random SH bands 1–3,
# rendered and reported), then runs the browser tests in headless Chromium.
# Needs the C++ build (MVGSR_BUILD_DIR, default build/), Node.js + npm and /usr/bin/chromium
# (scripts/install_deps.sh installs it). Screenshots: $MVGSR_BUILD_DIR/web_fixture/screenshots/.
set -euo pipefail
cd "$(dirname "$0")/../.."
BUILD_DIR=$(realpath "${MVGSR_BUILD_DIR:-build}")
BIN=$BUILD_DIR/bin
export OMP_WAIT_POLICY=${OMP_WAIT_POLICY:-passive}
start=$(date +%s)
web/scripts/build.sh
FIX=$BUILD_DIR/web_fixture
rm -rf "$FIX"
q=(--progress none --quiet)
"$BIN/mvgsr-import" "${q[@]}" data/sample -o "$FIX/clean"
"$BIN/mvgsr-robustify" "${q[@]}" "$FIX/clean" -o "$FIX/run" --rate 0.5 --seed 1
"$BIN/mvgsr-train" "${q[@]}" "$FIX/run" --iterations 600 --masks distractor-gt \
    --densify.from 100 --densify.until 500 --eval-every 200
"$BIN/mvgsr-render" "${q[@]}" "$FIX/run" --views test
"$BIN/mvgsr-eval" "${q[@]}" images "$FIX/run"
"$BIN/mvgsr-eval" "${q[@]}" images "$FIX/run" --views train --reference "$FIX/clean"
mkdir -p "$FIX/run/mesh"
"$BIN/mvgsr-convert" "${q[@]}" "$FIX/run/scene/gt/mesh.ply" "$FIX/run/mesh/mesh.glb"
"$BIN/mvgsr-convert" "${q[@]}" "$FIX/run/train/point_cloud.ply" "$FIX/model.splat"
"$BIN/mvgsr-report" "${q[@]}" "$FIX/run"
# The same run with view-dependent colour: 600 iterations leave the SH bands above 0 at zero.
mkdir -p "$FIX/run_sh/train"
cp -r "$FIX/run/scene" "$FIX/run/progress.jsonl" "$FIX/run_sh/"
node web/test/make_sh_model.mjs "$FIX/run/train/point_cloud.ply" "$FIX/run_sh/train/point_cloud.ply"
"$BIN/mvgsr-render" "${q[@]}" "$FIX/run_sh" --views test
"$BIN/mvgsr-report" "${q[@]}" "$FIX/run_sh"
echo "[web] fixture ready in $(( $(date +%s) - start )) s"
cd web
MVGSR_WEB_RUN="$FIX/run" MVGSR_WEB_RUN_SH="$FIX/run_sh" MVGSR_WEB_SHOTS="$FIX/screenshots" npm test --silent
echo "[web] done in $(( $(date +%s) - start )) s"
