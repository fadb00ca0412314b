#!/usr/bin/env bash
# Sets up (dependencies + Release build), then runs the whole ctest suite except the tests
# labelled known_failure (targets not met yet, each tracked by an open issue; listed at the end
# and runnable with `ctest --test-dir build -L known_failure`).
# Extra arguments go to ctest (e.g. scripts/test.sh -L sim, scripts/test.sh -LE slow).
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
BUILD_DIR=${BUILD_DIR:-build}
cd "$BUILD_DIR"
status=0
ctest --output-on-failure -j "${JOBS:-$(nproc)}" -LE known_failure "$@" || status=$?
known=$(ctest -N -L known_failure | grep -E '^\s+Test +#' | sed 's/.*: //' || true)
if [[ -n "$known" ]]; then
  echo "not run (label known_failure, see tests/CMakeLists.txt and the open issues):"
  echo "$known" | sed 's/^/  /'
fi
exit $status
