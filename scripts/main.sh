#!/usr/bin/env bash
# Builds FEWHA-bench (Release) and runs the main job, bench_fewha, on the embedded MAORY default.
# Installs the Debian packages it needs first (scripts/install-deps.sh).
# Usage: scripts/main.sh [bench_fewha options]   (build directory: build)
# Results go to fewha-results/<short host name>/ in the repository root, which git ignores
# (or to --out DIR); the committed reference results change only through
# scripts/refresh-reference.sh.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install-deps.sh
cmake -S . -B build -DCMAKE_BUILD_TYPE=Release
cmake --build build -j"$(nproc)" --target bench_fewha
./build/bench/bench_fewha --config maory "$@"
