#!/usr/bin/env bash
# The CI soak (docs/reliability.md, "Soak"): two short fewha_soak runs on MAORY, one on clean
# data and one with a bad WFS injected every 50 frames (the tolerant bad-frame path). Fails when
# resident memory grows by more than 1 MiB between the first and last quarter, the recursive
# residual drifts from b - M c by more than 1e-4 |b|, the solver's residual level grows by more
# than 1.5x, or any command or state is non-finite.
#
#   bash scripts/soak.sh BUILD_DIR [extra fewha_soak options]
#
# The full run (about 4 minutes here): BUILD_DIR/bench/fewha_soak   (100,000 frames, fewha-results/<host>/)
set -euo pipefail

if [ $# -lt 1 ]; then
  echo "usage: bash scripts/soak.sh BUILD_DIR [fewha_soak options]" >&2
  exit 2
fi
build_dir=$1
shift
soak="$build_dir/bench/fewha_soak"
if [ ! -x "$soak" ]; then
  cmake --build "$build_dir" --target fewha_soak -j2
fi

out_dir=$(mktemp -d "${TMPDIR:-/tmp}/fewha-soak.XXXXXX")
trap 'rm -rf "$out_dir"' EXIT
common=(--frames 2000 --max-rss-growth-kib 1024 --max-drift 1e-4 --max-residual-growth 1.5
        --out "$out_dir")

status=0
echo "== fewha_soak: 2000 MAORY frames, clean data"
"$soak" "${common[@]}" "$@" || status=1
echo "== fewha_soak: 2000 MAORY frames, a bad WFS every 50 frames"
"$soak" "${common[@]}" --fault-every 50 "$@" || status=1

if [ "$status" -ne 0 ]; then
  echo "fewha_soak: FAILED (see the figures above)"
  for md in "$out_dir"/*.md; do cat "$md"; done
  exit 1
fi
echo "fewha_soak: both runs within bounds"
