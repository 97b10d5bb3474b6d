#!/bin/bash
# fewha_soak --streaming: the soak through the streaming frame API passes, says so in its JSON,
# and its solver residuals (every 50 frames, with a bad WFS every 7 frames) equal those of the
# one-shot soak (the JSON's residual summary compared exactly, the CSV's samples as printed).
# Usage: check_soak_streaming.sh FEWHA_SOAK
set -u
soak=$(readlink -f "$1")
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
fail() { echo "FAIL: $*"; exit 1; }
"$soak" --help | grep -q -- "--streaming" || fail "--help does not list --streaming"
# Under AddressSanitizer the allocator's quarantine holds freed memory, so a 600-frame run's RSS
# grows by more than the soak's 1 MiB bound without a leak (LeakSanitizer checks leaks there);
# the bound stays as it is in every other build.
rss=()
[ -n "${ASAN_OPTIONS:-}" ] && rss=(--max-rss-growth-kib 65536)
for mode in streaming one-shot; do
  flag=""
  [ $mode = streaming ] && flag=--streaming
  "$soak" --config tiny --frames 600 --sample-every 50 --fault-every 7 $flag "${rss[@]}" \
    --out "$out/$mode" > "$out/$mode.log" 2>&1 || { cat "$out/$mode.log"; fail "$mode soak failed"; }
done
python3 - "$out" <<'PY' || fail "streaming soak differs from the one-shot soak"
import csv, glob, json, sys
d = sys.argv[1]
def load(mode):
    j = json.load(open(glob.glob(f"{d}/{mode}/soak-*.json")[0]))
    rows = list(csv.DictReader(open([p for p in glob.glob(f"{d}/{mode}/soak-*.csv")
                                     if "-slow-" not in p and "-true-" not in p][0])))
    return j, [(r["frame"], r["residual"], r["rhs_norm"]) for r in rows]
s, s_rows = load("streaming")
o, o_rows = load("one-shot")
assert s["run"]["streaming"] is True and o["run"]["streaming"] is False
assert s["passed"], s["failures"]
assert s["bad_frames"]["faults_injected"] > 0
assert s["bad_frames"] == o["bad_frames"], (s["bad_frames"], o["bad_frames"])
assert s["residual"] == o["residual"], (s["residual"], o["residual"])
assert len(s_rows) >= 12 and s_rows == o_rows
PY
echo "streaming soak OK"
