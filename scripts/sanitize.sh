#!/usr/bin/env bash
# Builds the test suite with sanitizers (clang-14, -O1 -g, asserts on) and runs it with ctest.
#
#   bash scripts/sanitize.sh            AddressSanitizer + UndefinedBehaviorSanitizer over the whole
#                                       test suite (tiny, elt-half and MAORY: none needs excluding,
#                                       docs/reliability.md has the timings). This is what CI runs.
#   bash scripts/sanitize.sh --thread   ThreadSanitizer over the multi-threaded tests (OpenMP
#                                       variants, hybrid decomposition, thread-count determinism),
#                                       with LLVM's libomp and its Archer tool.
#
# Build directory: build-asan / build-tsan in the checkout (FEWHA_SANITIZE_BUILD_DIR overrides).
# Prints a summary and exits non-zero when the build or any test fails; timings and what each
# mode covers are in docs/reliability.md.
set -euo pipefail
cd "$(dirname "$0")/.."
root=$(pwd)

mode=address
case "${1:-}" in
  "") ;;
  --thread) mode=thread ;;
  *) echo "usage: bash scripts/sanitize.sh [--thread]" >&2; exit 2 ;;
esac

bash scripts/install-deps.sh

jobs=$(nproc)
if [ "$mode" = address ]; then
  build=${FEWHA_SANITIZE_BUILD_DIR:-build-asan}
  sanitize="address,undefined"
  bench=ON      # the bench_fewha tests run the real binary
  targets=()    # everything
else
  build=${FEWHA_SANITIZE_BUILD_DIR:-build-tsan}
  sanitize="thread"
  bench=OFF
  # The tests whose code runs in OpenMP parallel regions with several threads: the openmp and
  # hybrid instances of the variant tests and of the thread-count determinism tests.
  targets=()
  for src in tests/test_variants_*.cpp tests/test_determinism.cpp; do
    [ -e "$src" ] && targets+=(--target "$(basename "$src" .cpp)")
  done
  include='/"?(openmp|hybrid)"?( |$)'
fi

start=$(date +%s)
# No Python module: an instrumented extension cannot be loaded into an uninstrumented interpreter
# (its tests run in the normal build).
echo "== sanitize ($sanitize): configuring $build"
mkdir -p "$build"
CC=clang-14 CXX=clang++-14 cmake -S . -B "$build" \
  -DCMAKE_BUILD_TYPE=RelWithDebInfo -DCMAKE_CXX_FLAGS_RELWITHDEBINFO="-O1 -g" \
  -DFEWHA_SANITIZE="$sanitize" -DFEWHA_BUILD_BENCH="$bench" -DFEWHA_BUILD_TESTS=ON \
  -DFEWHA_BUILD_PYTHON=OFF \
  > "$build/configure.log" 2>&1 || { cat "$build/configure.log"; echo "sanitize: configure FAILED"; exit 1; }
echo "== sanitize ($sanitize): building (log: $build/build.log)"
if ! cmake --build "$build" -j"$jobs" "${targets[@]}" > "$build/build.log" 2>&1; then
  grep -E "error|Error" "$build/build.log" | head -40
  echo "sanitize ($sanitize): build FAILED (see $build/build.log)"
  exit 1
fi
built=$(date +%s)

# Every sanitizer report fails the process that raised it (and so its test): ASan aborts on the
# first error, UBSan is -fno-sanitize-recover, LeakSanitizer runs at exit, TSan halts on error.
export ASAN_OPTIONS="abort_on_error=1:detect_leaks=1:detect_stack_use_after_return=1:check_initialization_order=1:strict_init_order=1"
export UBSAN_OPTIONS="print_stacktrace=1:halt_on_error=1"
# libomp's own retired-thread structures are not ours (scripts/lsan.supp says which).
export LSAN_OPTIONS="suppressions=$root/scripts/lsan.supp"
if [ "$mode" = thread ]; then
  # Archer tells TSan about libomp's barriers, reductions and tasks (docs/reliability.md).
  export OMP_TOOL_LIBRARIES=/usr/lib/llvm-14/lib/libarcher.so
  export ARCHER_OPTIONS="verbose=1"
  export TSAN_OPTIONS="halt_on_error=1:second_deadlock_stack=1:suppressions=$root/scripts/tsan.supp"
  export OMP_NUM_THREADS=${OMP_NUM_THREADS:-2}
fi

echo "== sanitize ($sanitize): running ctest"
ctest_args=(--test-dir "$build" --output-on-failure -j"$jobs" --timeout 900)
[ "$mode" = address ] || ctest_args+=(-R "$include")
status=0
ctest "${ctest_args[@]}" > "$build/ctest.log" 2>&1 || status=$?
end=$(date +%s)

echo
echo "== sanitize ($sanitize) summary"
grep -E "tests passed|tests failed" "$build/ctest.log" || true
if [ "$status" -ne 0 ]; then
  echo "failed tests:"
  sed -n '/The following tests FAILED/,$p' "$build/ctest.log" | grep -E "^\s+[0-9]+ - " || true
  echo "sanitizer reports:"
  grep -E "ERROR: (AddressSanitizer|LeakSanitizer|ThreadSanitizer)|WARNING: ThreadSanitizer|runtime error:" \
    "$build/ctest.log" | sort | uniq -c | head -20 || true
fi
echo "build $((built - start)) s, tests $((end - built)) s, total $((end - start)) s (log: $build/ctest.log)"
if [ "$status" -ne 0 ]; then
  echo "sanitize ($sanitize): FAILED"
  exit 1
fi
echo "sanitize ($sanitize): OK"
