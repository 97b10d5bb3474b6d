#!/bin/bash
# bench_latency briefly on MAORY: its JSON, CSV and Markdown are written where --out says, hold
# both modes and the noise-floor probe with the frames asked for, and the packets' release
# errors; a sleeping producer sleeps (little CPU time) and is recorded as such; without --out the
# files go to fewha-results/<host>/; bad options are refused with exit status 2.
# Usage: check_bench_latency.sh BENCH_LATENCY
set -u
bench=$(readlink -f "$1")
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
fail() { echo "FAIL: $*"; exit 1; }

for opt in --readout-us --producer --no-noise-probe --noise-probe-repeats; do
  "$bench" --help | grep -q -- "$opt" || fail "--help does not list $opt"
done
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
    # Release errors: a packet is never out before its time.
    err = m["release_error_us"]
    assert 0 <= err["all"]["median"] <= err["all"]["p99.9"] <= err["all"]["max"], err
    assert err["all"]["n"] == 40 * 9 and err["frame_max"]["all"]["n"] == 40, err
    assert err["frame_max"]["all"]["median"] >= err["all"]["median"], err
assert d["run"]["producer_mode"] == "spin" and d["run"]["producer_cpu_seconds"] > 0, d["run"]
# The noise probe (on by default): one sample per frame pair, identical output every time.
p = d["noise_probe"]
assert p["enabled"] and p["samples"] == 40 and len(p["sample_duration_us"]) == 40, p.keys()
assert len(p["sample_clean"]) == 40 and p["clean_samples"] == sum(p["sample_clean"])
assert p["repeats"] >= 1 and p["calibration"].startswith("warm-up medians"), p["calibration"]
assert p["output_identical"] is True
s = p["duration_us"]["all"]
assert 0 < s["median"] <= s["p99"] <= s["p99.9"] <= s["max"] and s["rms_jitter"] >= 0, s
assert p["duration_us"]["clean"]["n"] == p["clean_samples"]
assert p["verdict"].startswith("noise floor: the machine's own jitter for identical work"), p
assert "streaming: latency RMS jitter" in p["verdict"], p["verdict"]
PY
if /usr/bin/python3 -c "import matplotlib" 2> /dev/null; then
  /usr/bin/python3 "$(dirname "$0")/../bench/plot_latency.py" "$stem.json" > /dev/null ||
    fail "bench/plot_latency.py failed"
  [ -s "$stem.png" ] || fail "no histogram $stem.png"
fi
rows=$(wc -l < "$stem.csv")
head -1 "$stem.csv" | grep -q "last_share_us,finish_us" || fail "CSV header lacks the critical-path columns"
[ "$rows" -eq 121 ] || fail "CSV has $rows lines, expected 121 (header + 2 x 40 + 40 probe)"
head -1 "$stem.csv" | grep -q ",clean,release_error_max_us," || fail "CSV lacks the release error"
[ "$(grep -c '^noise-probe,' "$stem.csv")" -eq 40 ] || fail "CSV lacks the 40 noise-probe rows"
grep -q "streaming, clean" "$stem.md" || fail "Markdown lacks the streaming row"
grep -q "noise probe, clean" "$stem.md" || fail "Markdown lacks the noise probe"
grep -q "^- noise floor: " "$stem.md" || fail "Markdown lacks the noise-floor verdict"
grep -q "Release time error" "$stem.md" || fail "Markdown lacks the release errors"
grep -q "streaming latency / one-shot" "$out/log.txt" || fail "no latency ratio printed"
grep -q "^noise floor: the machine's own jitter for identical work" "$out/log.txt" ||
  fail "no noise-floor verdict printed"

# A sleeping producer sharing the reconstructor's cores, the probe's repeats given: the file
# says so and the producer used a small part of the readout's CPU time (a spinning one uses it
# all); without the probe nothing of it is written.
"$bench" --config maory --frames 20 --warmup 2 --recorded 2 --readout-us 3000 --threads 2 \
  --producer sleep --mode streaming --noise-probe-repeats 2 --no-plot --out "$out/sleep" \
  > "$out/sleep.log" 2>&1 || { cat "$out/sleep.log"; fail "the --producer sleep run failed"; }
ls "$out/sleep"/latency-maory-*-2t-sleep.json > /dev/null 2>&1 || fail "no -sleep JSON written"
python3 - "$out"/sleep/latency-maory-*-2t-sleep.json <<'PY' || fail "--producer sleep JSON"
import json, sys
d = json.load(open(sys.argv[1]))
run = d["run"]
assert run["producer_mode"] == "sleep" and run["threads"] == 2, run
readout_cpu = 22 * 3000e-6  # (frames + warm-up) x readout
assert 0 <= run["producer_cpu_seconds"] < 0.25 * readout_cpu, run["producer_cpu_seconds"]
p = d["noise_probe"]
assert p["repeats"] == 2 and p["calibration"] == "--noise-probe-repeats", p["calibration"]
assert p["output_identical"] is True and p["samples"] == 20
err = d["modes"][0]["release_error_us"]["all"]
assert err["n"] == 20 * 9 and 0 <= err["median"] <= err["max"], err
PY
"$bench" --frames 3 --warmup 1 --recorded 2 --mode one-shot --no-noise-probe --no-plot \
  --out "$out/noprobe" > "$out/noprobe.log" 2>&1 ||
  { cat "$out/noprobe.log"; fail "the --no-noise-probe run failed"; }
python3 -c "import json, sys; assert json.load(open(sys.argv[1]))['noise_probe'] == {'enabled': False}" \
  "$out"/noprobe/latency-maory-*.json || fail "--no-noise-probe still wrote a probe"
grep -q "noise floor" "$out/noprobe.log" && fail "--no-noise-probe still printed a verdict"
[ "$(grep -c '^noise-probe,' "$out"/noprobe/latency-maory-*.csv)" -eq 0 ] ||
  fail "noise-probe CSV rows without the probe"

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
"$bench" --producer lazy --frames 2 --out "$out" 2> "$out/err.txt" > /dev/null
[ $? -eq 2 ] && grep -q "spin or sleep" "$out/err.txt" || fail "a bad --producer was not refused"
"$bench" --noise-probe-repeats -3 --frames 2 --out "$out" 2> "$out/err.txt" > /dev/null
[ $? -eq 2 ] && grep -q "noise-probe-repeats" "$out/err.txt" ||
  fail "a negative --noise-probe-repeats was not refused"
echo "bench_latency outputs OK"
