#!/usr/bin/env bash
# ctest default_output_outside_source: without --out every program writes to
# fewha-results/<short host name>/ in the current directory, never into the source tree, and a
# run from the root of a checkout (as scripts/main.sh does) leaves `git status` clean.
#
#   bash tests/check_default_output.sh SOURCE_DIR BUILD_DIR
#
# 1. bench_fewha, fewha sim, fewha_soak, fewha_mvm, fewha_roofline and fewha_roofline_report
#    run (tiny sizes, few frames) from an empty temporary directory: their files must appear
#    under it, and no file of SOURCE_DIR (outside .git and build directories) may change.
# 2. fewha_roofline with an --out it cannot create fails at once, before measuring.
# 3. A copy of the source tree as a fresh git repository (with this tree's .gitignore):
#    bench_fewha run from its root must leave `git status --porcelain` empty.
set -euo pipefail
src=$(cd "$1" && pwd)
build=$(cd "$2" && pwd)
work=$(mktemp -d "${TMPDIR:-/tmp}/fewha-default-output.XXXXXX")
trap 'rm -rf "$work"' EXIT
host=$(hostname)
host=${host%%.*}
failures=0
fail() { echo "FAIL: $*"; failures=$((failures + 1)); }
run() {  # run LOG COMMAND...: the command's output goes to LOG, shown on failure
  local log=$1
  shift
  local status=0
  "$@" > "$log" 2>&1 || status=$?
  if [ $status -ne 0 ]; then
    fail "$* exited with status $status"
    cat "$log"
  fi
}
# Every file of the source tree changed since the stamp, outside .git and the build directories.
changed_in_source() {
  find "$src" \( -path "$src/.git" -o -path "$src/build*" -o -path "$src/Testing" -o \
                 -path "$build" \) -prune -o -type f -newer "$work/stamp" -print
}
have_git=0
git -C "$src" rev-parse --git-dir > /dev/null 2>&1 && have_git=1
status_before=""
[ $have_git = 1 ] && status_before=$(git -C "$src" status --porcelain --untracked-files=all)

# 1. From an empty directory outside the source tree.
touch "$work/stamp"
sleep 1  # a file written in the same second as the stamp might not count as newer
mkdir "$work/run"
cd "$work/run"
out="$work/run/fewha-results/$host"
run "$work/bench.log" "$build/bench/bench_fewha" --config tiny --variant scalar --threads 1 \
  --iters 1 --frames 2 --warmup 0 --no-plots
[ -s "$out/bench_fewha_tiny.json" ] || fail "bench_fewha wrote no $out/bench_fewha_tiny.json"
run "$work/sim.log" "$build/fewha" sim --config tiny --reconstructor fewha --iters 2 --frames 51 \
  --no-plots
ls "$out"/sim/*/result.json > /dev/null 2>&1 || fail "fewha sim wrote no $out/sim/*/result.json"
run "$work/soak.log" "$build/bench/fewha_soak" --config tiny --frames 2000 --max-rss-growth-kib 65536
ls "$out"/soak-tiny-*.json > /dev/null 2>&1 || fail "fewha_soak wrote no $out/soak-tiny-*.json"
run "$work/mvm.log" "$build/roofline/fewha_mvm" --config tiny --no-estimate --threads 1 \
  --iters 2 --frames 2 --warmup 1
[ -s "$out/mvm_tiny.json" ] || fail "fewha_mvm wrote no $out/mvm_tiny.json"
run "$work/roofline.log" "$build/roofline/fewha_roofline" --threads 1 --reps 1 \
  --sample-seconds 0.001 --dram-cap-mb 1
[ -s "$out/roofline.json" ] || fail "fewha_roofline wrote no $out/roofline.json"
run "$work/report.log" "$build/roofline/fewha_roofline_report" --config tiny --threads 1 \
  --frames 2 --warmup 1 --python /nonexistent/python3
[ -s "$out/roofline_report_tiny.json" ] || fail "fewha_roofline_report wrote no $out/roofline_report_tiny.json"
changed=$(changed_in_source)
[ -z "$changed" ] || fail "files written in the source tree: $changed"
if [ $have_git = 1 ]; then
  status_after=$(git -C "$src" status --porcelain --untracked-files=all)
  [ "$status_before" = "$status_after" ] || fail "git status of $src changed:
$(diff <(echo "$status_before") <(echo "$status_after"))"
fi

# 2. An --out that cannot be created: fewha_roofline fails before its minute of measuring.
touch "$work/not-a-directory"
start=$(date +%s)
if "$build/roofline/fewha_roofline" --out "$work/not-a-directory/sub" > "$work/bad.log" 2>&1; then
  fail "fewha_roofline accepted an --out below a regular file"
fi
[ $(( $(date +%s) - start )) -le 5 ] || fail "fewha_roofline measured before checking --out"
grep -q "not-a-directory/sub" "$work/bad.log" || fail "the error does not name --out: $(cat "$work/bad.log")"

# 3. A run from the root of a checkout leaves git status clean.
if [ $have_git = 1 ]; then
  mkdir "$work/copy"
  (cd "$src" && git ls-files -z --cached --others --exclude-standard -- . ':!results' |
     tar --null -T - -cf -) | (cd "$work/copy" && tar -xf -)
  cd "$work/copy"
  git init -q . && git add -A && git -c user.name=test -c user.email=test@localhost commit -qm copy
  run "$work/bench-copy.log" "$build/bench/bench_fewha" --config tiny --variant scalar \
    --threads 1 --iters 1 --frames 2 --warmup 0 --no-plots
  dirty=$(git status --porcelain --untracked-files=all)
  [ -z "$dirty" ] || fail "bench_fewha from the root of a checkout left: $dirty"
fi

[ $failures -eq 0 ] && echo "default output: outside the source tree, git status clean"
exit $(( failures > 0 ))
