"""The colours and markers every plot of the project shares (bench/plot_scaling.py,
roofline/plot_roofline.py, sim/plot_sim.py, bench/plot_latency.py), so that a kernel variant or a
controller looks the same in every figure.

A variant not listed gets a colour chosen from its name alone (not from its position in a plot),
so it too is the same in every plot. Memory-level roofs use colours no variant uses.
"""
import zlib

VARIANT_COLOURS = {
    "scalar": "tab:gray",
    "openmp": "tab:blue",
    "avx2": "tab:red",
    "hybrid": "tab:purple",
    "avx512": "tab:cyan",
    "hybrid-avx512": "tab:pink",
    "highway-avx2": "navy",
    "highway-avx512": "teal",
}
VARIANT_MARKERS = {
    "scalar": "o",
    "openmp": "s",
    "avx2": "^",
    "hybrid": "D",
    "avx512": "v",
    "hybrid-avx512": "P",
    "highway-avx2": "X",
    "highway-avx512": "*",
}
# For variants not listed above: none of these is a listed variant's or a memory level's colour.
SPARE_COLOURS = ["darkgoldenrod", "magenta", "lime", "maroon", "slateblue", "darkkhaki"]
SPARE_MARKERS = ["<", ">", "h", "p", "8", "d"]

# Roofs of the roofline plot, one colour per memory level.
LEVEL_COLOURS = {"L1": "tab:green", "L1d": "tab:green", "L2": "tab:olive", "L3": "tab:orange",
                 "DRAM": "tab:brown"}

# Controllers of the closed-loop simulator: the colours of the paper's figures where it has them.
CONTROLLER_COLOURS = {"LS": "tab:green", "FEWHA-2": "tab:orange", "FEWHA-4": "tab:red",
                      "MAP": "tab:blue", "uncorrected": "0.55"}
SPARE_CONTROLLER_COLOURS = ["tab:purple", "tab:brown", "tab:pink", "tab:olive", "tab:cyan",
                            "navy", "darkgoldenrod", "teal"]

# bench_latency's series: the two frame modes and the noise-floor probe (identical work, the
# machine's own jitter: black, the floor under the others).
LATENCY_COLOURS = {"one-shot": "tab:blue", "streaming": "tab:orange", "noise-probe": "black"}


def _by_name(name, choices):
    return choices[zlib.crc32(name.encode("utf-8")) % len(choices)]


def variant_colour(variant):
    """The fixed colour of a kernel variant."""
    return VARIANT_COLOURS.get(variant) or _by_name(variant, SPARE_COLOURS)


def variant_marker(variant):
    """The fixed marker of a kernel variant."""
    return VARIANT_MARKERS.get(variant) or _by_name(variant, SPARE_MARKERS)


def latency_colour(series):
    """The fixed colour of a bench_latency series (one-shot, streaming, noise-probe)."""
    return LATENCY_COLOURS.get(series) or _by_name(series, SPARE_COLOURS)


def level_colour(level):
    return LEVEL_COLOURS.get(level, "tab:olive")


class ControllerColours:
    """One colour per controller label: the paper's where it has one, else the next spare colour
    (controllers are named by their parameters, e.g. "FEWHA-2 alpha 3", so the order of first use
    decides; plot_sim.py uses one instance per figure)."""

    def __init__(self):
        self.given = {}

    def __call__(self, label):
        if label in CONTROLLER_COLOURS:
            return CONTROLLER_COLOURS[label]
        if label not in self.given:
            spare = SPARE_CONTROLLER_COLOURS
            self.given[label] = spare[len(self.given) % len(spare)]
        return self.given[label]


def import_path():
    """This folder, for sys.path in a plot script run from anywhere."""
    import os
    return os.path.dirname(os.path.abspath(__file__))
