#!/usr/bin/python3
"""Histogram of a bench_latency run: latency from the last WFS packet to the commands, one-shot
against streaming, all samples and clean samples (no thread waited for a CPU), with the noise
probe's durations (identical work every sample: the machine's own jitter) drawn over them.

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

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "plotting"))
import plot_style  # noqa: E402  (the colours shared by every plot)


def load(path):
    with open(path, encoding="utf-8") as f:
        data = json.load(f)
    if data.get("schema") != "fewha-bench/latency" or "modes" not in data:
        sys.exit(f"plot_latency.py: {path} is not a bench_latency JSON file")
    return data


def series_of(data, clean_only):
    """(name, samples, statistics, style) of every series: the frame modes' latencies and the
    noise probe's durations (when it ran)."""
    out = []
    for m in data["modes"]:
        lat = m["frame_latency_us"]
        if clean_only:
            lat = [x for x, c in zip(lat, m["frame_clean"]) if c]
        out.append((m["mode"], lat, m["latency_us"]["clean" if clean_only else "all"], "-"))
    probe = data.get("noise_probe", {})
    if probe.get("enabled"):
        dur = probe["sample_duration_us"]
        if clean_only:
            dur = [x for x, c in zip(dur, probe["sample_clean"]) if c]
        name = f"noise probe ({probe['repeats']} x M, identical work)"
        out.append((name, dur, probe["duration_us"]["clean" if clean_only else "all"], "--"))
    return out


def colour(name):
    return plot_style.latency_colour("noise-probe" if name.startswith("noise probe") else name)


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
    for ax, clean_only in zip(axes, (False, True)):
        series = series_of(data, clean_only)
        every = [x for _, samples, _, _ in series for x in samples]
        if not every:
            ax.text(0.5, 0.5, "no clean samples", ha="center", transform=ax.transAxes)
            continue
        lo, hi = min(every), max(every)
        for name, samples, s, style in series:
            if not samples:
                continue
            label = (f"{name}: {len(samples)} samples, median {s['median']:.0f} us, "
                     f"p99.9 {s['p99.9']:.0f} us, RMS jitter {s['rms_jitter']:.1f} us")
            ax.hist(samples, bins=80 if hi > lo else 1, range=(lo, hi), histtype="step",
                    linestyle=style, color=colour(name), label=label)
        ax.set_yscale("log")
        ax.set_xlabel("latency from the last WFS packet to the commands; probe: duration (us)")
        ax.set_ylabel("frames")
        ax.set_title("clean samples (no thread waited for a CPU)" if clean_only
                     else "all samples", fontsize=9)
        ax.legend(fontsize=7)
    fig.suptitle(f"{run['config']}, {run['variant']}, {run['threads']} thread(s), "
                 f"{run['iterations']} PCG iterations, readout {run['readout_us']:.0f} us, "
                 f"order {run['order']}, producer {run.get('producer_mode', 'spin')}",
                 fontsize=10)
    fig.tight_layout()
    tmp = out + ".tmp.png"
    fig.savefig(tmp, dpi=120)
    os.replace(tmp, out)
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
