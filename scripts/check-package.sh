#!/usr/bin/env bash
# Builds the consumer example (examples/consumer: find_package(fewha) / add_subdirectory) the way
# a user would, with the CMake text exactly as README.md shows it, and runs it.
# Usage: scripts/check-package.sh BUILD_DIR install|add_subdirectory [CONFIG]
#   install           installs BUILD_DIR (already built) into BUILD_DIR/package-test/prefix and
#                     builds the consumer against that prefix (ctest: cmake_package_install)
#   add_subdirectory  builds the consumer with this checkout as its subdirectory (compiles the
#                     core library again; .ci/run runs it)
# CONFIG (default maory) is what the example reconstructs. Fails when README.md's CMake example
# and examples/consumer/CMakeLists.txt differ, or any step fails.
set -euo pipefail
src=$(cd "$(dirname "$0")/.." && pwd)
build=$(realpath -m "${1:?usage: check-package.sh BUILD_DIR install|add_subdirectory [CONFIG]}")
mode=${2:?usage: check-package.sh BUILD_DIR install|add_subdirectory [CONFIG]}
config=${3:-maory}
work="$build/package-test/$mode"
rm -rf "$work"
mkdir -p "$work/src"

# The README's CMake block (the one after the readme-example: cmake marker), as written.
awk '/<!-- readme-example: cmake -->/{m=1; next} m && /^```cmake/{on=1; next}
     on && /^```/{exit} on{print}' "$src/README.md" > "$work/src/CMakeLists.txt"
if ! cmp -s "$work/src/CMakeLists.txt" "$src/examples/consumer/CMakeLists.txt"; then
  echo "check-package: README.md's CMake example differs from examples/consumer/CMakeLists.txt:"
  diff "$work/src/CMakeLists.txt" "$src/examples/consumer/CMakeLists.txt" || true
  exit 1
fi
cp "$src/examples/consumer/reconstruct_maory.cpp" "$work/src/"

launcher=()
if command -v ccache > /dev/null; then launcher=(-DCMAKE_CXX_COMPILER_LAUNCHER=ccache); fi
case "$mode" in
  install)
    cmake --install "$build" --prefix "$work/prefix" > "$work/install.log"
    cmake -S "$work/src" -B "$work/build" -DCMAKE_BUILD_TYPE=Release "${launcher[@]}" \
          -DCMAKE_PREFIX_PATH="$work/prefix" > "$work/configure.log"
    ;;
  add_subdirectory)
    cmake -S "$work/src" -B "$work/build" -DCMAKE_BUILD_TYPE=Release "${launcher[@]}" \
          -DFEWHA_SOURCE_DIR="$src" > "$work/configure.log"
    ;;
  *) echo "check-package: unknown mode '$mode' (install or add_subdirectory)"; exit 2 ;;
esac
# The default target: inside the consumer only the core library and the example are built.
cmake --build "$work/build" -j"$(nproc)" > "$work/build.log" ||
  { tail -40 "$work/build.log"; echo "check-package: $mode: consumer build FAILED"; exit 1; }
"$work/build/reconstruct_maory" "$config" 3
echo "check-package: $mode: OK"
