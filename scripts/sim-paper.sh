#!/usr/bin/env bash
# Reproduces the closed-loop results (README "Does FEWHA reconstruct?",
# docs/simulation.md) with `fewha sim`: the tuning sweeps, the comparison of FEWHA-2, FEWHA-4,
# exact MAP and LS at high and low flux on MAORY and elt-half, and the r0 series.
#
#   bash scripts/sim-paper.sh [BUILD_DIR] [OUT_DIR] [STEP ...]
#
# BUILD_DIR defaults to build-sim, OUT_DIR to fewha-results/<host>/sim. STEPs (default: all, in this
# order): tune-gain tune-noise tune-ls compare r0 elt-half iters. The tuned values live in
# configs/maory-high-flux.toml and configs/maory-low-flux.toml: the sweeps of tune-* start from
# them, and compare / r0 use them. Each MAORY step takes minutes (docs/simulation.md has the
# times); the LS model (about 1 minute at MAORY) is cached in ~/.cache/fewha-bench.
set -euo pipefail
cd "$(dirname "$0")/.."
build=${1:-build-sim}
out=${2:-fewha-results/$(hostname -s)/sim}
shift $(( $# > 2 ? 2 : $# ))
steps=("$@")
[ ${#steps[@]} -eq 0 ] && steps=(tune-gain tune-noise tune-ls compare r0 elt-half iters)

bash scripts/install-deps.sh
cmake -S . -B "$build" -DCMAKE_BUILD_TYPE=Release -DFEWHA_BUILD_TESTS=OFF > /dev/null
cmake --build "$build" -j"$(nproc)" --target fewha_cli > /dev/null
fewha="$build/fewha"
frames_tune=400   # 0.8 s of telescope time, 50 warm-up frames
frames=500        # 1 s

run() { echo "+ $*"; "$@"; }
for step in "${steps[@]}"; do
  case "$step" in
    tune-gain)
      run "$fewha" sim sweep --config maory --photons 10000 --alpha 10,20,30,50,80 --gain 0.6,0.8 \
        --frames $frames_tune --out "$out/tuning/maory-high-alpha-gain"
      run "$fewha" sim sweep --config maory --photons 500 --alpha 0.5,1,2,4 --gain 0.4,0.5,0.6 \
        --frames $frames_tune --out "$out/tuning/maory-low-alpha-gain"
      ;;
    tune-noise)
      for flux in high low; do
        run "$fewha" sim sweep --config maory-$flux-flux --alpha-eta 0,0.2,0.5,1 --tau 0.3,1,3 \
          --frames $frames_tune --out "$out/tuning/maory-$flux-alpha-eta-tau"
      done
      ;;
    tune-ls)
      run "$fewha" sim sweep --config maory --reconstructor ls --photons 10000 \
        --ls-condition 1e3,3e3,1e4,3e4,1e5 --ls-gain 0.3,0.5 --frames $frames_tune \
        --out "$out/tuning/maory-high-ls"
      run "$fewha" sim sweep --config maory --reconstructor ls --photons 500 \
        --ls-condition 1e3,3e3,1e4,3e4,1e5 --ls-gain 0.3,0.5 --frames $frames_tune \
        --out "$out/tuning/maory-low-ls"
      ;;
    compare)
      for flux in high low; do
        run "$fewha" sim --config maory-$flux-flux --reconstructor all --frames $frames \
          --out "$out/compare-$flux"
      done
      ;;
    r0)
      run "$fewha" sim --config maory-high-flux --reconstructor fewha,ls --iters 2,4 \
        --r0 0.10,0.13,0.157,0.19,0.25 --frames $frames --out "$out/r0-high"
      ;;
    elt-half)
      # Whether MAORY's LS cut suits elt-half too (its NGSs are tip-tilt sensors, n_sub 1).
      run "$fewha" sim sweep --config elt-half --reconstructor ls --photons 10000 \
        --ls-condition 1e3,1e4,1e5,1e6 --ls-gain 0.5 --frames $frames \
        --out "$out/tuning/elt-half-high-ls"
      for flux in high low; do
        # elt-half with the MAORY-tuned parameters of that flux (the same d, asterisms, layers).
        cfg=$(mktemp --suffix=.toml)
        sed -e 's/^base = "maory"/base = "elt-half"/' -e "s/^name = .*/name = \"elt-half-$flux-flux\"/" \
          configs/maory-$flux-flux.toml > "$cfg"
        run "$fewha" sim --config "$cfg" --reconstructor all --frames $frames \
          --out "$out/compare-elt-half-$flux"
        rm -f "$cfg"
      done
      ;;
    iters)
      # The paper: 4 iterations improve slightly on 2, more do not help.
      run "$fewha" sim --config maory-high-flux --reconstructor fewha --iters 1,2,4,8 \
        --frames $frames --out "$out/iterations-high"
      ;;
    *) echo "sim-paper.sh: unknown step '$step' (tune-gain tune-noise tune-ls compare r0 elt-half iters)" >&2
       exit 2 ;;
  esac
done
