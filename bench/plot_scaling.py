#!/usr/bin/python3
"""Plots the two scalability curves of a bench_fewha run (as the paper's scalability figure).

    /usr/bin/python3 bench/plot_scaling.py fewha-results/<host>/bench_fewha_<config>.json

writes, next to the JSON (or under --out-prefix):
  <prefix>_iterations.png  time per frame versus PCG iterations at the iterations-table thread
                           count, one line per variant;
  <prefix>_threads.png     time per frame versus threads, one panel per iteration count of the
                           threads table (2 and 4), oversubscribed points hollow and shaded.
Lines are the median time per frame; the bars reach up to the 99th percentile and a cross marks
the maximum (real-time users care about the worst frame). Each PNG is written to a temporary
name and renamed, so a failed run never leaves half a file.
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
    if data.get("tool") != "bench_fewha" or "runs" not in data:
        raise ValueError(f"{path}: not a bench_fewha result (no 'tool': 'bench_fewha' and 'runs')")
    return data


def find(runs, variant, threads, iterations):
    for r in runs:
        if r["variant"] == variant and r["threads"] == threads and r["iterations"] == iterations:
            return r
    return None


def save(fig, path):
    tmp = path + ".tmp"
    fig.savefig(tmp, format="png", dpi=120, bbox_inches="tight")
    plt.close(fig)
    os.replace(tmp, path)


def dodge(xs, index, count):
    """Shifts series `index` of `count` a little along x so that their bars do not overlap."""
    return [x + 0.06 * (index - (count - 1) / 2) for x in xs]


# One fixed colour per variant, the same as in roofline/plot_roofline.py, so that a variant looks
# the same in every plot of the project; an unknown variant gets the next colour of the cycle.
VARIANT_COLORS = {"scalar": "tab:gray", "openmp": "tab:blue", "avx2": "tab:red",
                  "hybrid": "tab:purple", "highway-avx2": "tab:pink", "avx512": "tab:green",
                  "hybrid-avx512": "tab:olive"}


def variant_color(variant, index):
    cycle = ["tab:green", "tab:orange", "tab:brown", "tab:pink", "tab:olive", "tab:cyan"]
    return VARIANT_COLORS.get(variant, cycle[index % len(cycle)])


def draw_series(ax, xs, runs, color, label, oversubscribed=None):
    """Median line, bars up to p99, a cross at the maximum; hollow markers where oversubscribed."""
    med = [r["time_per_frame_ms"]["median"] for r in runs]
    p99 = [r["time_per_frame_ms"]["p99"] for r in runs]
    mx = [r["time_per_frame_ms"]["max"] for r in runs]
    ax.plot(xs, med, "-", color=color, label=label)
    ax.errorbar(xs, med, yerr=[[0] * len(med), [p - m for p, m in zip(p99, med)]], fmt="none",
                ecolor=color, capsize=3, alpha=0.7)
    ax.plot(xs, mx, "x", color=color, alpha=0.7)
    over = oversubscribed or [False] * len(xs)
    for x, y, o in zip(xs, med, over):
        ax.plot([x], [y], "o", color=color, markerfacecolor="white" if o else color)


def subtitle(data):
    m = data["machine"]
    # The commit is in the run record; files written before it had it under "build".
    commit = m.get("commit") or data.get("build", {}).get("commit", "?")
    return (f"{data['config']} on {m['host']} ({m['cpu_model']}, {m['physical_cores']} cores), "
            f"{data['sweep']['frames']} frames, commit {commit}")


def legend_notes(ax):
    ax.plot([], [], "k-", label="median")
    ax.errorbar([], [], yerr=[], fmt="none", ecolor="k", capsize=3, label="up to p99")
    ax.plot([], [], "kx", label="max")


def plot_iterations(data, path):
    sweep, runs = data["sweep"], data["runs"]
    threads = sweep["iterations_table_threads"]
    fig, ax = plt.subplots(figsize=(6.4, 4.4))
    for i, v in enumerate(sweep["variants"]):
        pts = [(k, find(runs, v, threads, k)) for k in sweep["iterations"]]
        pts = [(k, r) for k, r in pts if r is not None]
        if pts:
            draw_series(ax, dodge([k for k, _ in pts], i, len(sweep["variants"])),
                        [r for _, r in pts], variant_color(v, i), v)
    legend_notes(ax)
    ax.set_xlabel("PCG iterations per frame")
    ax.set_ylabel("time per frame [ms]")
    ax.set_yscale("log")
    ax.set_xticks(sweep["iterations"])
    ax.grid(True, which="both", alpha=0.3)
    ax.set_title(f"Time per frame vs PCG iterations, {threads} thread(s)\n{subtitle(data)}",
                 fontsize=9)
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    save(fig, path)


def plot_threads(data, path):
    sweep, runs = data["sweep"], data["runs"]
    cores = data["machine"]["physical_cores"]
    iters = sweep["threads_table_iterations"]
    fig, axes = plt.subplots(1, len(iters), figsize=(5.2 * len(iters), 4.4), squeeze=False,
                             sharey=True)
    for ax, k in zip(axes[0], iters):
        for i, v in enumerate(sweep["variants"]):
            pts = [(t, find(runs, v, t, k)) for t in sweep["threads"]]
            pts = [(t, r) for t, r in pts if r is not None]
            if pts:
                draw_series(ax, dodge([t for t, _ in pts], i, len(sweep["variants"])),
                            [r for _, r in pts], variant_color(v, i), v,
                            [r["oversubscribed"] for _, r in pts])
        if max(sweep["threads"]) > cores:
            ax.axvspan(cores + 0.5, max(sweep["threads"]) + 0.5, color="grey", alpha=0.15,
                       label="oversubscribed (hollow)")
        ax.set_xlabel("threads")
        ax.set_xticks(sweep["threads"])
        ax.set_yscale("log")
        ax.grid(True, which="both", alpha=0.3)
        ax.set_title(f"{k} PCG iterations", fontsize=9)
    axes[0][0].set_ylabel("time per frame [ms]")
    legend_notes(axes[0][-1])
    axes[0][-1].legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    fig.suptitle(f"Time per frame vs threads\n{subtitle(data)}", fontsize=9, y=1.04)
    save(fig, path)


def main(argv):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("json", help="bench_fewha_<config>.json written by bench_fewha")
    ap.add_argument("--out-prefix", help="output prefix (default: the JSON path without .json)")
    a = ap.parse_args(argv)
    try:
        data = load(a.json)
    except (OSError, ValueError) as e:
        print(f"plot_scaling.py: {e}", file=sys.stderr)
        return 1
    prefix = a.out_prefix or (a.json[:-5] if a.json.endswith(".json") else a.json)
    plot_iterations(data, prefix + "_iterations.png")
    plot_threads(data, prefix + "_threads.png")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
