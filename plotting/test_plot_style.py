"""Checks of plotting/plot_style.py (ctest plot_style): every known variant has its own colour and
marker, none is a memory level's colour, an unknown variant's colour depends on its name only, the
latency series have distinct colours, and the four plot scripts take their colours from this
module."""
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import plot_style  # noqa: E402

failures = []


def check(ok, what):
    if not ok:
        failures.append(what)


known = ["scalar", "openmp", "avx2", "hybrid", "avx512", "hybrid-avx512", "highway-avx2",
         "highway-avx512"]
colours = [plot_style.variant_colour(v) for v in known]
markers = [plot_style.variant_marker(v) for v in known]
check(len(set(colours)) == len(known), "variant colours not distinct: %s" % colours)
check(len(set(markers)) == len(known), "variant markers not distinct: %s" % markers)
levels = set(plot_style.LEVEL_COLOURS.values())
check(not levels & set(colours), "a variant shares a memory level's colour")
check(not levels & set(plot_style.SPARE_COLOURS), "a spare colour is a memory level's colour")
check(not set(colours) & set(plot_style.SPARE_COLOURS), "a spare colour is a variant's colour")
check(plot_style.variant_colour("some-new-variant") == plot_style.variant_colour("some-new-variant"),
      "an unknown variant's colour is not stable")
c = plot_style.ControllerColours()
check(c("MAP") == "tab:blue" and c("FEWHA-2") != c("FEWHA-4"), "controller colours")
check(c("FEWHA-2 alpha 3") == c("FEWHA-2 alpha 3") != c("FEWHA-2 alpha 5"), "spare controllers")
latency = [plot_style.latency_colour(s) for s in ("one-shot", "streaming", "noise-probe")]
check(len(set(latency)) == 3, "latency series colours not distinct: %s" % latency)

root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
for script in ("bench/plot_scaling.py", "roofline/plot_roofline.py", "sim/plot_sim.py",
               "bench/plot_latency.py"):
    with open(os.path.join(root, script), encoding="utf-8") as f:
        text = f.read()
    check("import plot_style" in text, script + " does not use plotting/plot_style.py")
    for own in ("VARIANT_COLORS", "COLORS = {", "MARKERS = {", "PAPER_COLOURS", "LEVEL_COLORS",
                "colours = {"):
        check(own not in text, script + " keeps its own table " + own)

for f in failures:
    print("FAIL:", f)
print("plot_style: %d checks failed" % len(failures) if failures else "plot_style: ok")
sys.exit(1 if failures else 0)
