#!/usr/bin/env bash
# Sets everything up (Debian packages), builds dangermap and runs the main job on the
# built-in default: the simulated workcell's camera rig mapped into a danger map.
# Extra arguments go to `dangermap map` (see `build/bin/dangermap map --help`).
set -euo pipefail
cd "$(dirname "$0")/.."

bash scripts/setup.sh
cmake -S . -B build -DCMAKE_BUILD_TYPE=Release
cmake --build build -j2 --target dangermap
build/bin/dangermap map --sim-seconds 10 --out out/map "$@"
