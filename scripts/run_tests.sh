#!/usr/bin/env bash
# Sets everything up (Debian packages), builds dangermap and runs the whole test suite
# (unit tests, the outside find_package test, and the benchmarks and comparison programs on
# tiny inputs). Usage: scripts/run_tests.sh [build-dir]
set -euo pipefail
cd "$(dirname "$0")/.."
build="${1:-build}"

bash scripts/setup.sh
extra=()
if [ "${CI:-}" = "true" ]; then extra+=(-DDANGERMAP_WERROR=ON); fi
cmake -S . -B "$build" -DCMAKE_BUILD_TYPE=Release "${extra[@]}"
cmake --build "$build" -j2
cd "$build"
ctest --output-on-failure -j2 --timeout 900
