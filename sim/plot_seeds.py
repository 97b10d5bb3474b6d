"""The seeds plot of `fewha sim --seeds N` (called by sim/plot_sim.py, docs/simulation.md):
left, each controller's mean LE Strehl against the off-axis position with its 95 % Student t
interval as error bars; right, the paired differences FEWHA - LS and FEWHA - MAP with theirs
(an interval clear of the zero line is a difference the seeds support)."""

import math

import matplotlib.pyplot as plt


def _value(x):
    return math.nan if x is None else x


def _bars(intervals):
    means = [_value(i["mean"]) for i in intervals]
    err = [[m - _value(i["lower"]) if i["lower"] is not None else 0 for m, i in zip(means, intervals)],
           [_value(i["upper"]) - m if i["upper"] is not None else 0 for m, i in zip(means, intervals)]]
    return means, err


def plot(data, colours, save, path):
    st = data["statistics"]
    xs = st["offsets_arcsec"]
    n = len(st["seeds"])
    fig, (left, right) = plt.subplots(1, 2, figsize=(11, 4.4))
    for c in st["controllers"]:
        if c["kind"] == "uncorrected":
            continue
        means, err = _bars(c["le_strehl"])
        left.errorbar(xs, means, yerr=err, marker="o", ms=4, capsize=3, color=colours(c["label"]),
                      label=c["label"])
    left.set_ylabel(f"LE Strehl at {st['science_wavelength_m'] * 1e6:g} \u00b5m")
    left.set_title(f"mean over {n} seeds, 95 % interval", fontsize=9)
    for k, d in enumerate(st["paired_differences"]):
        means, err = _bars(d["le_strehl_difference"])
        shift = 0.4 * (k - (len(st["paired_differences"]) - 1) / 2)  # keep the bars apart
        right.errorbar([x + shift for x in xs], means, yerr=err, marker="o", ms=4, capsize=3,
                       linestyle="--" if d["b"] == "MAP" else "-", color=colours(d["a"]),
                       label=f"{d['a']} - {d['b']}")
    right.axhline(0, color="k", lw=0.8)
    right.set_ylabel("paired LE Strehl difference")
    right.set_title("paired over the seeds, 95 % interval", fontsize=9)
    for ax in (left, right):
        ax.set_xlabel("off-axis position [arcsec]")
        ax.set_xticks(xs)
        ax.grid(True, alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=8)
    m = data.get("machine", {})
    ph = st["photons"]
    fig.suptitle(f"{st['config']}, r0 {st['r0_m']:g} m, {ph['lgs']:g} photons, {st['frames']} "
                 f"frames, {n} seeds; {m.get('host', '?')}, commit {m.get('commit', '?')}",
                 fontsize=9)
    save(fig, path)
