#!/usr/bin/env bash
# Builds web/dist (the viewer page that mvgsr-report inlines): npm ci when node_modules is
# missing or older than package-lock.json, then esbuild. Needs Node.js >= 20 and npm.
set -euo pipefail
cd "$(dirname "$0")/.."
if ! command -v npm >/dev/null; then
  echo "web/scripts/build.sh: npm not found; install Node.js >= 20 and npm" >&2
  exit 1
fi
if [[ ! -f node_modules/.package-lock.json || package-lock.json -nt node_modules/.package-lock.json ]]; then
  npm ci --no-audit --no-fund --loglevel=error
fi
npm run --silent build
