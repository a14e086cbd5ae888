#!/usr/bin/env bash
# Sets everything up (Debian packages), builds dangermap and runs the main job on the
# built-in default: the paper's whole-system experiments (Sec. IV-C, Table II) in the
# simulated workcell — four cameras, the mapping engine, the supervisor and the simulated
# UR5 — with 15 A->B->A returns per experiment.
# Extra arguments go to `dangermap sim experiments` (see `build/bin/dangermap sim experiments
# --help`; `--returns 2` for a short run).
set -euo pipefail
cd "$(dirname "$0")/.."

bash scripts/setup.sh
cmake -S . -B build -DCMAKE_BUILD_TYPE=Release
cmake --build build -j2 --target dangermap
build/bin/dangermap sim experiments --out out/experiments "$@"
