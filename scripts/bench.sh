#!/usr/bin/env bash
# Sets up, then runs every benchmark program (build/bench/bench_*) and writes the raw Google
# Benchmark JSON to out/bench/<stage>.json; finally assembles bench/RESULTS.md from the
# per-stage write-ups in bench/results/*.md. Usage: scripts/bench.sh [stage ...]
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
BUILD_DIR=${BUILD_DIR:-build}
mkdir -p out/bench
stages=("$@")
if ((${#stages[@]} == 0)); then
  for b in "$BUILD_DIR"/bench/bench_*; do stages+=("$(basename "$b" | sed 's/^bench_//')"); done
fi
for s in "${stages[@]}"; do
  echo "== bench_$s"
  "$BUILD_DIR/bench/bench_$s" --benchmark_out="out/bench/$s.json" --benchmark_out_format=json
done
scripts/assemble_bench_results.sh
