#!/usr/bin/env bash
# Installs missing Debian packages, configures and builds mvgsr (Release) into ./build.
# Usage: scripts/build.sh [--build-only-deps] [extra cmake args...]
set -euo pipefail
cd "$(dirname "$0")/.."
deps_flag=""
if [[ "${1:-}" == "--build-only-deps" ]]; then deps_flag="--build-only"; shift; fi
./scripts/install_deps.sh $deps_flag
BUILD_DIR=${MVGSR_BUILD_DIR:-build}
gen=()
if command -v ninja >/dev/null 2>&1; then gen=(-G Ninja); fi
if [[ ! -f "$BUILD_DIR/CMakeCache.txt" ]]; then
  cmake -S . -B "$BUILD_DIR" "${gen[@]}" -DCMAKE_BUILD_TYPE=Release "$@"
elif (($# > 0)); then
  cmake -S . -B "$BUILD_DIR" "$@"
fi
cmake --build "$BUILD_DIR" --parallel "$(nproc)"
# The page that mvgsr-report inlines (and so `mvgsr run`'s report): without Node.js and npm
# the C++ build still stands, and mvgsr run only warns that it wrote no report page.
web/scripts/build.sh ||
  echo "scripts/build.sh: web/dist not built (needs Node.js >= 20 and npm): no report pages" >&2
