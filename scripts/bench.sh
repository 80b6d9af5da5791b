#!/usr/bin/env bash
# Build (Release) and run every benchmark; each prints its own figures and the ratios against
# the peers it measures in the same run. Output is also saved to out/bench/<name>.txt.
#   scripts/bench.sh            all benchmarks
#   scripts/bench.sh collision  only those whose name contains "collision"
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
mkdir -p out/bench
filter="${1:-}"
found=0
for exe in build/fiore_bench_*; do
  [ -x "$exe" ] || continue
  name=$(basename "$exe")
  [[ -z "$filter" || "$name" == *"$filter"* ]] || continue
  found=1
  echo "=== $name"
  "$exe" | tee "out/bench/$name.txt"
done
if [ "$found" = 0 ]; then echo "bench: no benchmark matched '${filter}'"; exit 1; fi
