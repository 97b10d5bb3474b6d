#!/usr/bin/env bash
# Builds FEWHA-bench (Release) and runs the whole test suite with ctest.
# Installs the Debian packages it needs first (scripts/install-deps.sh).
# Usage: scripts/test.sh [BUILD_DIR]   (default: build)
set -euo pipefail
cd "$(dirname "$0")/.."
build=${1:-build}
bash scripts/install-deps.sh
cmake -S . -B "$build" -DCMAKE_BUILD_TYPE=Release
cmake --build "$build" -j"$(nproc)"
ctest --test-dir "$build" --output-on-failure -j"$(nproc)"
