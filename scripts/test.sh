#!/usr/bin/env bash
# The test command: installs what a fresh Debian 12 machine lacks, builds, runs the whole suite.
# Extra arguments go to ctest (e.g. -L io, -R colmap).
set -euo pipefail
cd "$(dirname "$0")/.."
./scripts/build.sh
BUILD_DIR=${MVGSR_BUILD_DIR:-build}
# Tests run as parallel processes on 2 cores: spinning OpenMP workers would steal the other
# process's core (libgomp spins by default), so idle workers sleep instead.
export OMP_WAIT_POLICY=${OMP_WAIT_POLICY:-passive}
ctest --test-dir "$BUILD_DIR" --output-on-failure --timeout 900 -j "$(nproc)" "$@"
[[ $# -gt 0 ]] || MVGSR_BUILD_DIR="$BUILD_DIR" ./web/test/run.sh  # browser tests (web/README.md), unless ctest args filter
