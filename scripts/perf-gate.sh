#!/usr/bin/env bash
# The CI performance gate (docs/perf-gate.md). Usage: scripts/perf-gate.sh BUILD_DIR
#
# 1. Runs BUILD_DIR/bench/perf_gate --quick against results/baseline.json: fails if any check
#    fails (a variant's speed-up over scalar significantly below its threshold, a deterministic
#    figure off its baseline value, or a callgrind instruction count of a frame or apply_M more
#    than 3 % above its baseline).
# 2. Self-checks: runs the DWT part again with FEWHA_GATE_SLOWDOWN=dwt:4 (the variants' DWT work
#    done 4 times in the timed region), and the instruction counts of the avx2 variant with
#    FEWHA_GATE_INJECT_INSTRUCTIONS=5 (5 % of the baseline count added inside each counted
#    region), and fails if either run does NOT fail, so every CI run proves that the gate can
#    catch a regression.
# Measurements go to BUILD_DIR/perf-gate/{gate,self-check,self-check-instructions}.json.
set -uo pipefail
if [ $# -ne 1 ]; then
  echo "usage: $0 BUILD_DIR   (the build directory that contains bench/perf_gate)" >&2
  exit 2
fi
build=$1
gate="$build/bench/perf_gate"
repo="$(cd "$(dirname "$0")/.." && pwd)"
baseline="$repo/results/baseline.json"
if [ ! -x "$gate" ]; then
  echo "perf-gate: $gate not found (build the perf_gate target first)" >&2
  exit 2
fi
out="$build/perf-gate"
mkdir -p "$out"
start=$SECONDS

echo "=== perf-gate: quick gate against $baseline"
rc=0
"$gate" --quick --baseline "$baseline" --json "$out/gate.json" || rc=$?
if [ "$rc" -ne 0 ]; then
  echo "perf-gate: FAILED (perf_gate exit status $rc; checks above, measurements in $out/gate.json)" >&2
  exit 1
fi

echo
echo "=== perf-gate self-check: FEWHA_GATE_SLOWDOWN=dwt:4 must make the gate fail"
rc=0
FEWHA_GATE_SLOWDOWN=dwt:4 "$gate" --quick --only dwt --baseline "$baseline" \
  --json "$out/self-check.json" || rc=$?
case "$rc" in
  1) echo "perf-gate self-check: the gate caught the 4x DWT slowdown, as it must" ;;
  0) echo "perf-gate self-check FAILED: a 4x DWT slowdown passed the gate" >&2
     exit 1 ;;
  *) echo "perf-gate self-check FAILED: perf_gate exit status $rc (an error, not a failed check)" >&2
     exit 1 ;;
esac
echo
echo "=== perf-gate self-check: FEWHA_GATE_INJECT_INSTRUCTIONS=5 must fail the instruction counts"
rc=0
FEWHA_GATE_INJECT_INSTRUCTIONS=5 "$gate" --only instructions --instruction-variants avx2 \
  --baseline "$baseline" --json "$out/self-check-instructions.json" || rc=$?
case "$rc" in
  1) echo "perf-gate self-check: the gate caught the +5 % instruction counts, as it must" ;;
  0) echo "perf-gate self-check FAILED: +5 % instructions passed the gate" >&2
     exit 1 ;;
  *) echo "perf-gate self-check FAILED: perf_gate exit status $rc (an error, not a failed check)" >&2
     exit 1 ;;
esac
echo "perf-gate: passed ($((SECONDS - start)) s)"
