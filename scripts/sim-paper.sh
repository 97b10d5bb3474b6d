#!/usr/bin/env bash
# Reproduces the closed-loop results (README "Does FEWHA reconstruct?",
# docs/simulation.md) with `fewha sim`: the tuning sweeps, the comparison of FEWHA-2, FEWHA-4,
# exact MAP and LS at high and low flux on MAORY and elt-half, the r0 series, the same
# comparison over 8 seeds with confidence intervals, and the paper's length (10,000 frames).
#
#   bash scripts/sim-paper.sh [BUILD_DIR] [OUT_DIR] [STEP ...]
#
# BUILD_DIR defaults to build-sim, OUT_DIR to fewha-results/<host>/sim. STEPs (default: all, in this
# order): tune-gain tune-noise tune-ls compare r0 elt-half iters seeds seeds-elt-half. Two more, not in the
# default list because of their cost: paper-length (FEWHA-2, FEWHA-4 and LS for 10,000 frames,
# 20 s at 500 Hz, on MAORY at high flux; MAP over the first second is the compare step's) and
# alpha-flux (one alpha at both fluxes, docs/simulation.md "One alpha across flux") and
# model-error (the same with a model-error variance in the noise model, same section) and
# model-error-maory (the built-in maory's model error against photon noise only on MAORY, 8 seeds).
# The photon-only values tuned per flux live in configs/maory-high-flux.toml and
# configs/maory-low-flux.toml: the sweeps of tune-noise start from them, and compare / r0 /
# seeds / paper-length use them (the built-in maory adds a model error and one alpha for both); tune-gain pins alpha_eta 0.2 and tau 1, the values it was run with. Each MAORY
# step takes minutes, seeds and paper-length hours (docs/simulation.md, "Run time"); the LS
# model (about 1 minute at MAORY) is cached in ~/.cache/fewha-bench.
set -euo pipefail
cd "$(dirname "$0")/.."
build=${1:-build-sim}
out=${2:-fewha-results/$(hostname -s)/sim}
shift $(( $# > 2 ? 2 : $# ))
steps=("$@")
all_steps="tune-gain tune-noise tune-ls compare r0 elt-half iters seeds seeds-elt-half paper-length alpha-flux model-error model-error-maory"
[ ${#steps[@]} -eq 0 ] && steps=(tune-gain tune-noise tune-ls compare r0 elt-half iters seeds seeds-elt-half)

bash scripts/install-deps.sh
cmake -S . -B "$build" -DCMAKE_BUILD_TYPE=Release -DFEWHA_BUILD_TESTS=OFF > /dev/null
cmake --build "$build" -j"$(nproc)" --target fewha_cli > /dev/null
fewha="$build/fewha"
frames_tune=400   # 0.8 s of telescope time, 50 warm-up frames
frames=500        # 1 s
seeds=${SIM_SEEDS:-8}                # realisations of the seeds step (SIM_SEEDS=4 for a quicker run)
seed_fluxes=${SIM_SEED_FLUXES:-high low}  # fluxes of the seeds step
paper_frames=10000  # the paper's 10,000 time steps (20 s at 500 Hz)

run() { echo "+ $*"; "$@"; }
for step in "${steps[@]}"; do
  case "$step" in
    tune-gain)
      run "$fewha" sim sweep --config maory-high-flux --photons 10000 --alpha 10,20,30,50,80 --gain 0.6,0.8 \
        --alpha-eta 0.2 --tau 1 --frames $frames_tune --out "$out/tuning/maory-high-alpha-gain"
      run "$fewha" sim sweep --config maory-high-flux --photons 500 --alpha 0.5,1,2,4 --gain 0.4,0.5,0.6 \
        --alpha-eta 0.2 --tau 1 --frames $frames_tune --out "$out/tuning/maory-low-alpha-gain"
      ;;
    tune-noise)
      for flux in high low; do
        run "$fewha" sim sweep --config maory-$flux-flux --alpha-eta 0,0.2,0.5,1 --tau 0.3,1,3 \
          --frames $frames_tune --out "$out/tuning/maory-$flux-alpha-eta-tau"
      done
      ;;
    tune-ls)
      run "$fewha" sim sweep --config maory-high-flux --reconstructor ls --photons 10000 \
        --ls-condition 1e3,3e3,1e4,3e4,1e5 --ls-gain 0.3,0.5 --frames $frames_tune \
        --out "$out/tuning/maory-high-ls"
      run "$fewha" sim sweep --config maory-high-flux --reconstructor ls --photons 500 \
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
    seeds)
      # The compare step over $seeds realisations: means with 95 % intervals, paired differences.
      for flux in $seed_fluxes; do
        run "$fewha" sim --config maory-$flux-flux --reconstructor all --frames $frames \
          --seeds $seeds --out "$out/seeds-$flux"
      done
      ;;
    seeds-elt-half)
      # The quick version of seeds: elt-half with MAORY's tuned high-flux parameters, 4 seeds
      # of 200 frames (0.4 s), all reconstructors.
      cfg=$(mktemp --suffix=.toml)
      sed -e 's/^base = "maory"/base = "elt-half"/' -e 's/^name = .*/name = "elt-half-high-flux"/' \
        configs/maory-high-flux.toml > "$cfg"
      run "$fewha" sim --config "$cfg" --reconstructor all --frames 200 --seeds 4 \
        --out "$out/seeds-elt-half-high"
      rm -f "$cfg"
      ;;
    paper-length)
      # The paper's highfluxVsTime figure: centre SE and LE Strehl against 20 s of time
      # (strehl_time.png of the run). MAP would multiply the cost (100-200 PCG iterations per
      # frame); its first second is in compare-high.
      run "$fewha" sim --config maory-high-flux --reconstructor fewha,ls --iters 2,4 \
        --frames $paper_frames --out "$out/paper-length-high"
      ;;
    alpha-flux)
      # Which unmodelled error makes the best alpha grow with the flux: FEWHA-4 alpha sweeps at
      # 500 and 10000 photons on elt-half (MAORY's tuned alpha_eta, tau, gains), 200 frames, with
      # the simulated truth stripped of one model error at a time (docs/simulation.md, "One
      # alpha across flux"): ref (none removed), matched (the truth is the reconstructor's 3
      # layers: no layer compression), coarse (1 sample per subaperture: the WFS is the
      # reconstructor's corner model), notilt (no LGS jitter), ideal (all three).
      tmp=$(mktemp -d)
      printf 'base = "elt-half"\nname = "eh-%s"\n[loop]\ngain = 0.6\n[reconstructor]\nalpha_eta = 0.5\ntau = 0.3\n' \
        ref > "$tmp/ref.toml"
      three='[atmosphere]\naltitudes = [0.0, 4000.0, 12700.0]\ncn2_percent = [75.0, 15.0, 10.0]\nwind_speeds = [6.0, 10.0, 20.0]\n'
      for t in matched coarse notilt ideal; do sed "s/eh-ref/eh-$t/" "$tmp/ref.toml" > "$tmp/$t.toml"; done
      printf "$three" >> "$tmp/matched.toml"
      printf '[sim]\nsamples_per_subap = 1\n' >> "$tmp/coarse.toml"
      printf '[sim]\nlgs_tip_tilt_rms_arcsec = 0.0\n' >> "$tmp/notilt.toml"
      printf "$three"'[sim]\nsamples_per_subap = 1\nlgs_tip_tilt_rms_arcsec = 0.0\n' >> "$tmp/ideal.toml"
      for t in ref matched coarse notilt ideal; do
        for flux in 500 10000; do
          gain=0.6; [ $flux = 500 ] && gain=0.4
          run "$fewha" sim sweep --config "$tmp/$t.toml" --iters 4 --alpha 0.3,1,3,10,30,100 \
            --gain $gain --photons $flux --frames 200 --out "$out/alpha-flux/$t-$flux"
        done
      done
      rm -rf "$tmp"
      ;;
    model-error)
      # The alpha-flux sweeps with a model-error slope variance in the reconstructor's noise
      # model (reconstructor.model_error_lgs / _ngs = each WFS's photon-noise variance at n_m
      # photons, docs/mathematics.md "Flux, alpha and a model-error variance"): is one alpha
      # within 0.005 LE Strehl of the best at 500 and 10000 photons? n_m = 556 is what the
      # alpha-flux step implies; SIM_MODEL_ERRORS picks the n_m (default 0 278 556 1112; "0" is
      # the photon-only control at the alphas around each flux's best). Then, at n_m = 556, the
      # elongation weight alpha_eta 0.5 / 1 with the alphas around the best (the model error
      # dilutes the elongation term, docs/simulation.md) and the model error in the photon
      # covariance's shape (model_error_shape = "elongated"); SIM_MODEL_ERROR_EXTRA picks these
      # (default 556eta 556el; empty skips them).
      tmp=$(mktemp -d)
      for nm in ${SIM_MODEL_ERRORS-0 278 556 1112} ${SIM_MODEL_ERROR_EXTRA-556eta 556el}; do
        eta=; shape=isotropic; name=$nm; dir=$nm
        case "$nm" in
          *eta) nm=${nm%eta}; name=$nm; dir=$nm-eta; eta=1 ;;
          *el) nm=${nm%el}; dir=$nm-el; shape=elongated ;;
        esac
        # sigma_g^2 = (2 pi d / 500 nm * f / 2.355)^2 / n_m (core/system.cpp, slope_noise_sigma)
        # for d = 0.5 m, f = 1.1" (LGS) and 1650 nm / 18.5 m (NGS).
        read -r me_lgs me_ngs < <(awk -v n="$nm" 'BEGIN { pi = atan2(0, -1); a = pi / 648000;
          if (n == 0) { print 0, 0; exit }
          k = 2 * pi * 0.5 / 500e-9 / 2.355;
          printf "%.6g %.6g\n", (k * 1.1 * a)^2 / n, (k * 1650e-9 / 18.5)^2 / n }')
        printf 'base = "elt-half"\nname = "eh-me%s"\n[loop]\ngain = 0.6\n[reconstructor]\nalpha_eta = 0.5\ntau = 0.3\nmodel_error_lgs = %s\nmodel_error_ngs = %s\nmodel_error_shape = "%s"\n' \
          "$name" "$me_lgs" "$me_ngs" "$shape" > "$tmp/me$name.toml"
        for flux in 500 10000; do
          gain=0.6; [ $flux = 500 ] && gain=0.4
          if [ -n "$eta" ]; then
            run "$fewha" sim sweep --config "$tmp/me$name.toml" --iters 4 --alpha 1,1.5,2 \
              --alpha-eta 0.5,1 --gain $gain --photons $flux --frames 200 \
              --out "$out/model-error/me$dir-$flux"
            continue
          fi
          alphas=0.3,0.5,1,1.5,2,3,5
          [ "$nm" = 0 ] && { alphas=10,30; [ $flux = 500 ] && alphas=1,3; }
          [ $shape = elongated ] && alphas=1,1.5,2
          run "$fewha" sim sweep --config "$tmp/me$name.toml" --iters 4 --alpha $alphas \
            --gain $gain --photons $flux --frames 200 --out "$out/model-error/me$dir-$flux"
        done
      done
      rm -rf "$tmp"
      ;;
    model-error-maory)
      # One alpha across flux on MAORY, 8 seeds of 500 frames (SIM_SEEDS), FEWHA-2: the built-in
      # maory's model error (n_m = 556, elongated) at alphas 0.5-4 against the photon-only
      # per-flux configurations at the alphas around their best, each flux's four sweeps on the
      # same atmospheres and noise per seed, then the paired table (sim/one_alpha_table.py).
      d="$out/model-error-maory"
      run "$fewha" sim sweep --config maory --alpha 0.5,0.7,1,1.5,2,3,4 --frames $frames \
        --seeds $seeds --out "$d/me556-el-high"
      run "$fewha" sim sweep --config maory --photons 500 --gain 0.4 \
        --alpha 0.5,0.7,1,1.5,2,3,4 --frames $frames --seeds $seeds --out "$d/me556-el-low"
      run "$fewha" sim sweep --config maory-high-flux --alpha 15,20,30,50 --frames $frames \
        --seeds $seeds --out "$d/me0-high"
      run "$fewha" sim sweep --config maory-low-flux --alpha 0.5,1,2 --frames $frames \
        --seeds $seeds --out "$d/me0-low"
      run python3 sim/one_alpha_table.py --flux 10000 "$d/me556-el-high" "$d/me0-high" \
        --flux 500 "$d/me556-el-low" "$d/me0-low" --out "$d/one-alpha.md"
      ;;
    *) echo "sim-paper.sh: unknown step '$step' ($all_steps)" >&2
       exit 2 ;;
  esac
done
