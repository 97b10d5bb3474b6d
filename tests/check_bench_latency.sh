#!/bin/bash
# bench_latency briefly on MAORY: its JSON, CSV and Markdown are written where --out says, hold
# both modes with the frames asked for; without --out they go to fewha-results/<host>/; bad
# options are refused with exit status 2.
# Usage: check_bench_latency.sh BENCH_LATENCY
set -u
bench=$(readlink -f "$1")
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
fail() { echo "FAIL: $*"; exit 1; }

"$bench" --help | grep -q -- "--readout-us" || fail "--help does not list --readout-us"
"$bench" --config maory --frames 40 --warmup 5 --recorded 4 --readout-us 200 --order reversed \
  --no-plot --out "$out" > "$out/log.txt" 2>&1 || { cat "$out/log.txt"; fail "the run failed"; }
stem=$(ls "$out"/latency-maory-*.json 2>/dev/null | head -1)
[ -n "$stem" ] || fail "no JSON written"
stem=${stem%.json}
for ext in json csv md; do [ -s "$stem.$ext" ] || fail "$stem.$ext missing or empty"; done
python3 - "$stem.json" <<'PY' || fail "JSON content"
import json, sys
d = json.load(open(sys.argv[1]))
assert d["schema"] == "fewha-bench/latency"
assert "load_average_start" in d["machine"] and "load_average_end" in d["machine"]
assert [m["mode"] for m in d["modes"]] == ["one-shot", "streaming"], d["modes"]
for m in d["modes"]:
    assert m["frames"] == 40 and len(m["frame_latency_us"]) == 40
    lat = m["latency_us"]["all"]
    assert 0 < lat["median"] <= lat["p99"] <= lat["p99.9"] <= lat["max"], lat
    assert lat["rms_jitter"] >= 0 and "clean" in m["latency_us"]
    assert len(m["arrival_to_command_us"]) == 9
    assert m["finish_us"]["all"]["median"] > 0
    # Streaming: the last packet's share is timed; one-shot has none.
    assert (m["last_packet_add_wfs_us"]["all"]["median"] > 0) == (m["mode"] == "streaming")
    # The first packet waited the whole readout at least (released 200 us * 8/9 before the last).
    assert m["arrival_to_command_us"][0]["all"]["median"] > lat["median"]
PY
if /usr/bin/python3 -c "import matplotlib" 2> /dev/null; then
  /usr/bin/python3 "$(dirname "$0")/../bench/plot_latency.py" "$stem.json" > /dev/null ||
    fail "bench/plot_latency.py failed"
  [ -s "$stem.png" ] || fail "no histogram $stem.png"
fi
rows=$(wc -l < "$stem.csv")
head -1 "$stem.csv" | grep -q "last_share_us,finish_us" || fail "CSV header lacks the critical-path columns"
[ "$rows" -eq 81 ] || fail "CSV has $rows lines, expected 81 (header + 2 x 40)"
grep -q "streaming, clean" "$stem.md" || fail "Markdown lacks the streaming row"
grep -q "streaming latency / one-shot" "$out/log.txt" || fail "no latency ratio printed"

# Without --out: fewha-results/<short host>/ in the current directory.
host=$(hostname)
host=${host%%.*}
mkdir "$out/cwd"
(cd "$out/cwd" && "$bench" --frames 3 --warmup 1 --recorded 2 --mode streaming --no-plot \
  > "$out/cwd.log" 2>&1) || { cat "$out/cwd.log"; fail "the run without --out failed"; }
ls "$out/cwd/fewha-results/$host"/latency-maory-*.json > /dev/null 2>&1 ||
  fail "without --out nothing was written to fewha-results/$host/"

"$bench" --order 0,0,1 --frames 2 --out "$out" > /dev/null 2>&1
[ $? -eq 2 ] || fail "a bad --order was not refused with status 2"
"$bench" --mode sideways --frames 2 --out "$out" > /dev/null 2>&1
[ $? -eq 2 ] || fail "a bad --mode was not refused with status 2"
echo "bench_latency outputs OK"
