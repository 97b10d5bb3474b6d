#!/usr/bin/env bash
# Installs the Debian packages FEWHA-bench builds, tests and plots with.
# Idempotent: does nothing when every package is already present.
set -euo pipefail
packages=(
  build-essential cmake pkg-config git
  libgtest-dev libgmock-dev libbenchmark-dev
  libeigen3-dev libboost-dev libhwloc-dev hwloc libfftw3-dev likwid
  libopenblas-dev liblapacke-dev
  libtomlplusplus-dev libcli11-dev nlohmann-json3-dev
  xtensor-dev xtl-dev
  clang-14 libomp-14-dev libclang-rt-14-dev
  python3-numpy python3-pywt python3-matplotlib
  valgrind ccache
  libhwy-dev pybind11-dev python3-pybind11 libcfitsio-dev python3-pytest
)
missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -eq 0 ]; then
  exit 0
fi
echo "install-deps: installing ${missing[*]}" >&2
SUDO=""
[ "$(id -u)" -eq 0 ] || SUDO="sudo"
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -qq
$SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
