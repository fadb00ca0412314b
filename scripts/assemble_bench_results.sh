#!/usr/bin/env bash
# Assembles bench/RESULTS.md from bench/results/<stage>.md (one section per stage).
set -euo pipefail
cd "$(dirname "$0")/.."
out=bench/RESULTS.md
tmp=$(mktemp)
{
  echo "# Benchmark results"
  echo
  echo "Every stage's speed, measured by the Google Benchmark programs in \`bench/\` (run them all"
  echo "with \`scripts/bench.sh\`; raw JSON lands in \`out/bench/\`). Each section names the machine it"
  echo "ran on. Benchmarks are not tests: no test depends on the machine's speed. From 14 Dec 2026"
  echo "(session 11) on, the benchmarks run with the memory policy of the \`drapelab\` CLI, freed"
  echo "memory kept for reuse (core/memory_policy.h; \`DRAPELAB_KEEP_FREED_MEMORY=0\` switches it off);"
  echo "figures before that date ran with the C library's defaults."
  echo
  for f in bench/results/*.md; do
    [[ -f "$f" ]] || continue
    cat "$f"
    echo
  done
} > "$tmp"
mv "$tmp" "$out"
echo "wrote $out"
