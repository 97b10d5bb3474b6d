#!/usr/bin/env bash
# Re-runs the reference results that README and docs quote, on this machine, into
# results/reference/<short host name>/ (the only command that writes there; every program
# writes to fewha-results/<host>/ in the current directory by default). Run it on a quiet
# machine: it refuses to start when the 1-minute load average exceeds half the cores (set
# FEWHA_REFRESH_FORCE=1 to run anyway; the load is recorded either way), and it records the load
# average before and after every step in refresh-reference.log beside the results (each result
# file also carries it in its run record).
#
#   bash scripts/refresh-reference.sh [BUILD_DIR] [STEP ...]
#
# BUILD_DIR defaults to build-reference (configured Release, portable, as the committed results).
# STEPs (default: all, in this order):
#   bench     bench_fewha --config maory (the default sweep)
#   roofline  fewha_roofline, then fewha_roofline_report (MAORY)
#   simd      bench_kernels: avx2 against highway-avx2 and avx512, one thread, per family
#             (bench_kernels_simd.json and .md via bench/compare_variants.py; README table)
#   mvm       fewha_mvm --config maory, and the two convergence runs of docs/mvm.md
#   soak      fewha_soak: 100,000 MAORY frames clean, with --refresh-interval 1000, and with
#             --fault-every 50, and 100,000 through the streaming frame API (--streaming)
#   latency   bench_latency --config maory (100,000 frames per mode; docs/latency.md)
#   python    python/bench_step.py: what Reconstructor.step() adds per MAORY frame (docs/python.md)
#   sim       scripts/sim-paper.sh (the closed-loop results; the longest step, hours on 2 cores)
# Then review the diff (git diff --stat results/reference/) and commit it; docs/benchmarks.md
# ("Reference results") says what to update in README and docs.
set -euo pipefail
cd "$(dirname "$0")/.."
build=${1:-build-reference}
shift $(( $# > 0 ? 1 : 0 ))
steps=("$@")
[ ${#steps[@]} -eq 0 ] && steps=(bench roofline simd mvm soak latency python sim)
for s in "${steps[@]}"; do
  case $s in bench|roofline|simd|mvm|soak|latency|python|sim) ;; *) echo "unknown step '$s'" >&2; exit 2 ;; esac
done

host=$(hostname -s)
ref=results/reference/$host
mkdir -p "$ref"
log=$ref/refresh-reference.log
cores=$(nproc)
load() { cut -d' ' -f1-3 /proc/loadavg; }
note() { echo "$(date -u +%Y-%m-%dT%H:%M:%SZ) $*" | tee -a "$log"; }

load1=$(cut -d' ' -f1 /proc/loadavg)
if awk -v l="$load1" -v c="$cores" 'BEGIN { exit !(l > 0.5 * c) }'; then
  if [ "${FEWHA_REFRESH_FORCE:-0}" != 1 ]; then
    echo "refresh-reference: load average $load1 on $cores cores: not a quiet machine" >&2
    echo "(wait, or set FEWHA_REFRESH_FORCE=1 to measure anyway; the load is recorded)" >&2
    exit 1
  fi
  note "WARNING: started with load average $load1 on $cores cores (FEWHA_REFRESH_FORCE=1)"
fi

cmake -S . -B "$build" -DCMAKE_BUILD_TYPE=Release -DFEWHA_BUILD_TESTS=OFF
cmake --build "$build" -j"$cores" --target bench_fewha fewha_cli fewha_roofline \
  fewha_roofline_report fewha_mvm fewha_soak bench_latency fewha_python bench_kernels
note "refresh in $ref, commit $(git rev-parse --short=12 HEAD)$(git diff --quiet HEAD -- || echo ' (dirty)'), steps ${steps[*]}"

run_step() {
  local name=$1
  shift
  note "$name: start, load average $(load)"
  "$@"
  note "$name: end, load average $(load)"
}

for s in "${steps[@]}"; do
  case $s in
    bench)
      run_step bench "$build/bench/bench_fewha" --config maory --out "$ref" ;;
    roofline)
      run_step roofline "$build/roofline/fewha_roofline" --out "$ref"
      run_step roofline_report "$build/roofline/fewha_roofline_report" --config maory --out "$ref" ;;
    simd)
      run_step simd "$build/bench/bench_kernels" \
        --benchmark_filter='/(avx2|highway-avx2|avx512)/threads:1$' --benchmark_repetitions=3 \
        --benchmark_min_time=0.1 --benchmark_out="$ref/bench_kernels_simd.json" \
        --benchmark_out_format=json > /dev/null
      /usr/bin/python3 bench/compare_variants.py "$ref/bench_kernels_simd.json" --reference avx2 \
        --variants highway-avx2,avx512 > "$ref/bench_kernels_simd.md" ;;
    mvm)
      run_step mvm "$build/roofline/fewha_mvm" --config maory --out "$ref"
      run_step mvm_convergence "$build/roofline/fewha_mvm" --config maory --out "$ref" \
        --threads 1 --iters 2,4,10,30,100 --suffix _convergence
      run_step mvm_convergence_no_augment "$build/roofline/fewha_mvm" --config maory \
        --out "$ref" --threads 1 --iters 2,4,10,30,100,300 --no-augment \
        --suffix _convergence_no_augment ;;
    soak)
      run_step soak "$build/bench/fewha_soak" --out "$ref" || true  # a failed bound is a result too
      run_step soak_refresh "$build/bench/fewha_soak" --refresh-interval 1000 --out "$ref" || true
      run_step soak_faults "$build/bench/fewha_soak" --fault-every 50 --out "$ref" || true
      run_step soak_streaming "$build/bench/fewha_soak" --streaming --out "$ref" || true ;;
    latency)
      run_step latency "$build/bench/bench_latency" --config maory --out "$ref" ;;
    python)
      run_step python env PYTHONPATH="$build/python" /usr/bin/python3 python/bench_step.py \
        --config maory --variant avx2 --threads 1 --frames 2000 --warmup 100 \
        --out "$ref/python_step_overhead_maory.json" ;;
    sim)
      run_step sim bash scripts/sim-paper.sh "$build" "$ref/sim" ;;
  esac
done
note "done"
echo "review: git status results/reference/; git diff --stat results/reference/"
