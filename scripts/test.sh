#!/usr/bin/env bash
# The test command: installs what a fresh Debian 12 machine lacks, builds, runs the whole suite.
# Extra arguments go to ctest (e.g. -L io, -R colmap).
set -euo pipefail
cd "$(dirname "$0")/.."
./scripts/build.sh
BUILD_DIR=${MVGSR_BUILD_DIR:-build}
ctest --test-dir "$BUILD_DIR" --output-on-failure --timeout 900 -j "$(nproc)" "$@"
