#!/usr/bin/env bash
# Sets up (dependencies + Release build), then runs the whole pipeline on the bundled synthetic
# drape: synth → capture → measure → maps → fit, printing true versus estimated parameters.
# Outputs go to out/demo (or the folder given with --out). Extra arguments go to `drapelab demo`.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
exec "${BUILD_DIR:-build}/apps/drapelab" demo --out out/demo "$@"
