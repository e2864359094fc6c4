#!/usr/bin/env bash
# Installs the Debian 12 packages mvgsr needs to build, test and run. Idempotent: only missing
# packages are installed, so a warm machine pays ~1 s. Uses sudo when not root.
set -euo pipefail

build_pkgs=(
  build-essential cmake pkg-config ninja-build
  libeigen3-dev libopencv-dev libexpected-dev libcli11-dev doctest-dev nlohmann-json3-dev
  libnanoflann-dev libtinygltf-dev libfmt-dev zlib1g-dev libpng-dev
  libglfw3-dev libegl-dev libgl-dev libopengl-dev libgles-dev libimgui-dev libstb-dev
  libgl1-mesa-dri libegl-mesa0
)
test_pkgs=(
  colmap xvfb xauth chromium
  python3-numpy python3-scipy python3-opencv python3-skimage python3-open3d python3-torch
)
want=("${build_pkgs[@]}")
if [[ "${1:-}" != "--build-only" ]]; then want+=("${test_pkgs[@]}"); fi

missing=()
for p in "${want[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done
if ((${#missing[@]} == 0)); then
  echo "[install_deps] all ${#want[@]} packages present"
  exit 0
fi
echo "[install_deps] installing: ${missing[*]}"
SUDO=""
if [[ $(id -u) -ne 0 ]]; then SUDO="sudo"; fi
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -qq
$SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}"
