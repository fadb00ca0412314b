#!/usr/bin/env bash
# Sets up (dependencies + Release build), then runs the whole ctest suite.
# Extra arguments go to ctest (e.g. scripts/test.sh -L sim, scripts/test.sh -LE slow).
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
BUILD_DIR=${BUILD_DIR:-build}
cd "$BUILD_DIR"
ctest --output-on-failure -j "${JOBS:-$(nproc)}" "$@"
