#!/usr/bin/env bash
# Installs drapelab's Debian dependencies (with sudo when not root), then configures and builds
# in Release. Idempotent: packages already present are not reinstalled, and an up-to-date build
# does nothing. Environment: BUILD_DIR (default build), BUILD_TYPE (default Release),
# DRAPELAB_CMAKE_ARGS (extra cmake arguments), SKIP_APT=1 to skip package installation.
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$(pwd)
BUILD_DIR=${BUILD_DIR:-build}
BUILD_TYPE=${BUILD_TYPE:-Release}

PACKAGES=(
  build-essential cmake ninja-build ccache pkg-config
  libeigen3-dev libceres-dev libopencv-dev libsuitesparse-dev libopenblas-dev
  libpng-dev libjpeg62-turbo-dev libhdf5-dev libusb-1.0-0-dev libgtest-dev libgmock-dev googletest libbenchmark-dev
  libcli11-dev nlohmann-json3-dev python3-h5py python3-numpy
)

if [[ "${SKIP_APT:-0}" != 1 ]]; then
  missing=()
  for p in "${PACKAGES[@]}"; do
    dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
  done
  if ((${#missing[@]})); then
    SUDO=""
    if [[ $(id -u) != 0 ]]; then SUDO=sudo; fi
    echo "setup: installing ${missing[*]}"
    $SUDO apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
  else
    echo "setup: all ${#PACKAGES[@]} Debian packages present"
  fi
fi

export CCACHE_DIR=${CCACHE_DIR:-$HOME/.cache/ccache}
JOBS=${JOBS:-$(nproc)}
if [[ ! -f "$BUILD_DIR/build.ninja" ]]; then
  cmake -S "$ROOT" -B "$BUILD_DIR" -G Ninja -DCMAKE_BUILD_TYPE="$BUILD_TYPE" ${DRAPELAB_CMAKE_ARGS:-}
fi
cmake --build "$BUILD_DIR" -j "$JOBS"
echo "setup: built $BUILD_DIR/apps/drapelab"
