#!/usr/bin/env bash
# Builds the libFuzzer targets (clang-14, ASan + UBSan) and fuzzes each for a bounded time:
#   fuzz_config  TOML text  -> fewha::parse_config   seeds fuzz/corpus/config, dict fuzz/config.dict
#   fuzz_npy     .npy bytes -> fewha::read_npy       seeds fuzz/corpus/npy,    dict fuzz/npy.dict
#   fuzz_fits    FITS bytes -> fewha::read_fits      seeds fuzz/corpus/fits,   dict fuzz/fits.dict
#   fuzz_cli_number  option value / output name -> CLI11 finite check, output helper
#                                                    seeds fuzz/corpus/cli_number, dict fuzz/cli_number.dict
# First every saved finding (tests/data/fuzz_regressions/) is replayed through the instrumented
# targets, then all fuzz at once (one process per target on the cores) for FEWHA_FUZZ_SECONDS (default 60) seconds.
# Fails on any crash, sanitizer report, hang (> 10 s for one input) or out-of-memory (> 2 GB);
# the input is then saved under <build>/fuzz-artifacts/ -- make it a regression input
# (docs/reliability.md says how). Build directory: build-fuzz (FEWHA_FUZZ_BUILD_DIR overrides).
set -euo pipefail
cd "$(dirname "$0")/.."
build=$(realpath -m "${FEWHA_FUZZ_BUILD_DIR:-build-fuzz}")
seconds=${FEWHA_FUZZ_SECONDS:-60}
targets=(config npy fits cli_number)

bash scripts/install-deps.sh

start=$(date +%s)
echo "== fuzz: configuring and building $build"
mkdir -p "$build"
CC=clang-14 CXX=clang++-14 cmake -S . -B "$build" \
  -DCMAKE_BUILD_TYPE=RelWithDebInfo -DCMAKE_CXX_FLAGS_RELWITHDEBINFO="-O1 -g" \
  -DFEWHA_SANITIZE=address,undefined -DFEWHA_BUILD_FUZZ=ON \
  -DFEWHA_BUILD_TESTS=OFF -DFEWHA_BUILD_BENCH=OFF > "$build/configure.log" 2>&1 ||
  { cat "$build/configure.log"; echo "fuzz: configure FAILED"; exit 1; }
if ! cmake --build "$build" -j"$(nproc)" --target fuzz_config fuzz_npy fuzz_fits fuzz_cli_number > "$build/fuzz-build.log" 2>&1; then
  grep -E "error|Error" "$build/fuzz-build.log" | head -40
  echo "fuzz: build FAILED (see $build/fuzz-build.log)"
  exit 1
fi
built=$(date +%s)

export ASAN_OPTIONS="abort_on_error=1:detect_leaks=1"
export UBSAN_OPTIONS="print_stacktrace=1:halt_on_error=1"
# read_npy's round trip writes here (fuzz/fuzz_checks.hpp), inside the build directory.
export TMPDIR="$build/fuzz-tmp"
mkdir -p "$TMPDIR" "$build/fuzz-artifacts"

status=0
declare -A result
echo "== fuzz: replaying tests/data/fuzz_regressions/"
for t in "${targets[@]}"; do
  inputs=(tests/data/fuzz_regressions/"$t"/*)
  if [ -e "${inputs[0]}" ]; then
    if "$build/fuzz/fuzz_$t" "${inputs[@]}" > "$build/fuzz-replay-$t.log" 2>&1; then
      echo "   fuzz_$t: ${#inputs[@]} saved inputs replayed cleanly"
    else
      echo "   fuzz_$t: a saved input FAILS again (see $build/fuzz-replay-$t.log):"
      grep -E "ERROR|runtime error|Running:|deadly" "$build/fuzz-replay-$t.log" | head -10
      status=1
    fi
  fi
done

echo "== fuzz: ${seconds} s per target"
pids=()
for t in "${targets[@]}"; do
  # libFuzzer adds what it finds to the first corpus directory: a scratch copy in the build
  # directory, so the seeds in the repository stay as they are.
  work="$build/fuzz-corpus/$t"
  mkdir -p "$work"
  "$build/fuzz/fuzz_$t" "$work" "fuzz/corpus/$t" -dict="fuzz/$t.dict" \
    -max_total_time="$seconds" -timeout=10 -rss_limit_mb=2048 -print_final_stats=1 \
    -artifact_prefix="$build/fuzz-artifacts/$t-" > "$build/fuzz-$t.log" 2>&1 &
  pids+=($!)
done
for i in "${!targets[@]}"; do
  t=${targets[$i]}
  if wait "${pids[$i]}"; then result[$t]=ok; else result[$t]=FAILED; status=1; fi
done
end=$(date +%s)

echo
echo "== fuzz summary"
for t in "${targets[@]}"; do
  log="$build/fuzz-$t.log"
  runs=$(grep -E "^stat::number_of_executed_units" "$log" | tail -1 | awk '{print $2}' || true)
  cov=$(grep -E "^#[0-9]+" "$log" | tail -1 | grep -oE "cov: [0-9]+ ft: [0-9]+ corp: [0-9]+" || true)
  echo "fuzz_$t: ${result[$t]}, ${runs:-?} inputs in ${seconds} s, ${cov:-no coverage line} (log: $log)"
  if [ "${result[$t]}" != ok ]; then
    grep -E "ERROR: |runtime error:|SUMMARY:|Test unit written to" "$log" | awk '!seen[$0]++' |
      head -8 | sed 's/^/   /'
  fi
done
echo "build $((built - start)) s, replay + fuzzing $((end - built)) s, total $((end - start)) s"
if [ "$status" -ne 0 ]; then
  echo "fuzz: FAILED -- inputs in $build/fuzz-artifacts/; each becomes a file under"
  echo "tests/data/fuzz_regressions/<target>/ replayed by tests/test_fuzz_regressions.cpp"
  exit 1
fi
echo "fuzz: OK"
