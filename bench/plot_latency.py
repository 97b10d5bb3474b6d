#!/usr/bin/python3
"""Histogram of a bench_latency run: latency from the last WFS packet to the commands, one-shot
against streaming, all samples and clean samples (no thread waited for a CPU).

    /usr/bin/python3 bench/plot_latency.py fewha-results/<host>/latency-<config>-<variant>-<n>t.json

writes <json without .json>.png next to the JSON (or --out PATH), through a temporary name and a
rename, so a failed run never leaves half a file. The y axis is logarithmic: the tail is the point.
"""

import argparse
import json
import os
import sys

import matplotlib

matplotlib.use("Agg")  # no display needed
import matplotlib.pyplot as plt  # noqa: E402


def load(path):
    with open(path, encoding="utf-8") as f:
        data = json.load(f)
    if data.get("schema") != "fewha-bench/latency" or "modes" not in data:
        sys.exit(f"plot_latency.py: {path} is not a bench_latency JSON file")
    return data


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("json", help="bench_latency's JSON output")
    parser.add_argument("--out", help="PNG to write (default: next to the JSON)")
    args = parser.parse_args()
    data = load(args.json)
    out = args.out or os.path.splitext(args.json)[0] + ".png"
    run = data["run"]
    modes = data["modes"]
    if not any(m["frame_latency_us"] for m in modes):
        sys.exit("plot_latency.py: no frames in the file")
    # Left all samples over their whole range, right the clean ones over theirs (on a loaded
    # machine the disturbed frames would squeeze the clean distribution into one bin).
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.5))
    colours = {"one-shot": "tab:blue", "streaming": "tab:orange"}
    for ax, clean_only in zip(axes, (False, True)):
        series = []
        for m in modes:
            lat = m["frame_latency_us"]
            if clean_only:
                lat = [x for x, c in zip(lat, m["frame_clean"]) if c]
            series.append((m, lat))
        every = [x for _, lat in series for x in lat]
        if not every:
            ax.text(0.5, 0.5, "no clean samples", ha="center", transform=ax.transAxes)
            continue
        lo, hi = min(every), max(every)
        for m, lat in series:
            s = m["latency_us"]["clean" if clean_only else "all"]
            label = (f"{m['mode']}: {len(lat)} frames, median {s['median']:.0f} us, "
                     f"p99.9 {s['p99.9']:.0f} us, RMS jitter {s['rms_jitter']:.1f} us")
            ax.hist(lat, bins=80 if hi > lo else 1, range=(lo, hi), histtype="step",
                    color=colours.get(m["mode"]), label=label)
        ax.set_yscale("log")
        ax.set_xlabel("latency from the last WFS packet to the commands (us)")
        ax.set_ylabel("frames")
        ax.set_title("clean samples (no thread waited for a CPU)" if clean_only
                     else "all samples", fontsize=9)
        ax.legend(fontsize=7)
    fig.suptitle(f"{run['config']}, {run['variant']}, {run['threads']} thread(s), "
                 f"{run['iterations']} PCG iterations, readout {run['readout_us']:.0f} us, "
                 f"order {run['order']}", fontsize=10)
    fig.tight_layout()
    tmp = out + ".tmp.png"
    fig.savefig(tmp, dpi=120)
    os.replace(tmp, out)
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
