#!/usr/bin/env bash
# Builds FEWHA-bench (Release) and runs the main job, bench_fewha, on the embedded MAORY default.
# Installs the Debian packages it needs first (scripts/install-deps.sh).
# Usage: scripts/main.sh [bench_fewha options]   (build directory: build)
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install-deps.sh
cmake -S . -B build -DCMAKE_BUILD_TYPE=Release
cmake --build build -j"$(nproc)" --target bench_fewha
./build/bench/bench_fewha --config maory "$@"
