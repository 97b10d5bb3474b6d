#!/usr/bin/python3
"""Plots of `fewha sim` results (docs/simulation.md), drawn from the JSON files it writes.

    /usr/bin/python3 sim/plot_sim.py [--only run|summary|sweep|seeds] DIR

run      DIR/result.json  -> DIR/strehl_time.png   centre SE (left) and LE (middle) Strehl against
                                                   time, one colour per controller (the paper's
                                                   highfluxVsTime figure), and with exact MAP in
                                                   the run each controller's LE Strehl minus MAP's
                                                   (right);
                             DIR/strehl_field.png  LE Strehl against the off-axis position, and
                                                   with exact MAP in the run the difference to
                                                   MAP's (right).
summary  DIR/summary.json -> DIR/strehl_field_r0.png  LE Strehl against the off-axis position,
                                                   one panel per r0 (a row per photon flux), when
                                                   the runs have several r0;
                             DIR/strehl_flux.png   high against low flux (line style per flux):
                                                   centre LE Strehl against time and LE Strehl
                                                   against the off-axis position, at one r0 (the
                                                   middle of the list), when the runs have several
                                                   photon fluxes.
sweep    DIR/sweep.json   -> DIR/sweep.png         LE Strehl (centre and field mean) against each
                                                   swept parameter: every combination as a dot,
                                                   the best over the other parameters as a line,
                                                   the best combination as a star.
seeds    DIR/seeds.json   -> DIR/strehl_field_seeds.png  mean LE Strehl over the seeds against the
                                                   off-axis position with 95 % error bars, and
                                                   the paired differences FEWHA - LS / - MAP
                                                   with theirs (sim/plot_seeds.py).
Without --only, every kind whose JSON is in DIR is drawn (a sweep directory's result.json is a
sweep's and is left alone). Colours follow the paper: LS green, FEWHA-2 orange, FEWHA-4 red.
Each PNG is written to a temporary name and renamed, so a failure never leaves half a file.
"""

import argparse
import json
import math
import os
import sys

import matplotlib

matplotlib.use("Agg")  # no display needed
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.ticker import MaxNLocator  # noqa: E402

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "plotting"))
import plot_style  # noqa: E402  (the colours shared by every plot)

FLUX_STYLES = ["-", "--", ":", "-."]
Colours = plot_style.ControllerColours  # one instance per figure


def load(path, expected_file):
    with open(path, encoding="utf-8") as f:
        data = json.load(f)
    if data.get("tool") != "fewha sim" or data.get("file") != expected_file:
        raise ValueError(f"{path}: not a fewha sim {expected_file} file")
    return data


def save(fig, path):
    tmp = path + ".tmp"
    fig.savefig(tmp, format="png", dpi=120, bbox_inches="tight")
    plt.close(fig)
    os.replace(tmp, path)
    print(f"plot_sim.py: wrote {path}")


def value(x):
    """JSON null (a non-finite value) as NaN, which matplotlib leaves out."""
    return math.nan if x is None else x


def photons_text(photons):
    lgs, ngs = photons["lgs"], photons["ngs"]
    return f"{lgs:g}" if lgs == ngs else f"{lgs:g} LGS / {ngs:g} NGS"


def settings_text(s):
    return (f"{s['config']}, r0 {s['r0_m']:g} m, {photons_text(s['photons'])} photons/subap/frame, "
            f"{s['frames']} frames at {s['loop_rate_hz']:g} Hz")


def machine_text(data):
    m = data.get("machine", {})
    return f"{m.get('host', '?')}, commit {m.get('commit', '?')}"


def wavelength_text(s):
    return f"{s['science_wavelength_m'] * 1e6:g} \u00b5m"


def controllers_of(data):
    """(label, controller) pairs with the uncorrected reference last."""
    pairs = [(c["label"], c) for c in data["controllers"]]
    return pairs + [("uncorrected", data["uncorrected"])]


# ------------------------------------------------------------------------------------------------
# One run.

def plot_time(data, path):
    s = data["settings"]
    rate, warmup = s["loop_rate_hz"], s["warmup_frames"]
    colours = Colours()
    # With exact MAP in the run, a third panel shows every other controller's LE Strehl minus
    # MAP's: FEWHA-2, FEWHA-4 and MAP lie within a few 0.001 of each other, too close to tell
    # apart on the Strehl axis.
    exact = next((c for label, c in controllers_of(data) if label == "MAP"), None)
    fig, axes = plt.subplots(1, 3 if exact else 2, figsize=(16.5 if exact else 11, 4.2),
                             sharey=False)
    ax_se, ax_le = axes[0], axes[1]
    for label, c in controllers_of(data):
        series = c["per_frame_centre"]
        t = [i / rate for i in range(len(series["se_strehl"]))]
        style = dict(color=colours(label), lw=0.8 if label == "uncorrected" else 1.1)
        ax_se.plot(t, [value(v) for v in series["se_strehl"]], label=label, **style)
        # The long exposure starts after the warm-up (its value is 0 before).
        le = [math.nan if i < warmup else value(v) for i, v in enumerate(series["le_strehl"])]
        ax_le.plot(t, le, label=label, **style)
        if exact and label not in ("MAP", "uncorrected"):
            ref = exact["per_frame_centre"]["le_strehl"]
            diff = [math.nan if i < warmup or a is None or b is None else a - b
                    for i, (a, b) in enumerate(zip(series["le_strehl"], ref))]
            axes[2].plot(t[:len(diff)], diff, label=label, **style)
    if exact:
        ax_d = axes[2]
        ax_d.axhline(0, color=colours("MAP"), lw=0.8, label="MAP")
        ax_d.axvline(warmup / rate, color="k", lw=0.6, ls=":")
        ax_d.set_xlabel("time [s]")
        ax_d.xaxis.set_major_locator(MaxNLocator(6))
        ax_d.set_ylabel(f"centre LE Strehl minus MAP's at {wavelength_text(s)}")
        ax_d.grid(True, alpha=0.3)
        ax_d.set_title("difference to exact MAP (long exposure)", fontsize=9)
    for ax, name in ((ax_se, "SE"), (ax_le, "LE")):
        ax.axvline(warmup / rate, color="k", lw=0.6, ls=":")
        ax.set_xlabel("time [s]")
        ax.xaxis.set_major_locator(MaxNLocator(6))
        ax.set_ylabel(f"centre {name} Strehl at {wavelength_text(s)}")
        ax.grid(True, alpha=0.3)
    ax_se.set_title("short exposure (dotted: end of the warm-up)", fontsize=9)
    ax_le.set_title("long exposure since the warm-up", fontsize=9)
    ax_le.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    if exact:
        ax_le.legend(fontsize=8, loc="lower right")
    fig.suptitle(f"Centre Strehl against time\n{settings_text(s)}; {machine_text(data)}",
                 fontsize=9, y=1.04)
    save(fig, path)


def draw_field(ax, controllers, colours, style="-", suffix="", with_uncorrected=True):
    for label, c in controllers:
        if label == "uncorrected" and not with_uncorrected:
            continue
        xs = [p["offset_arcsec"] for p in c["field"]]
        ys = [value(p["le_strehl"]) for p in c["field"]]
        ax.plot(xs, ys, style, marker="o", ms=4, color=colours(label), label=label + suffix)
    ax.set_xlabel("off-axis position [arcsec]")
    ax.grid(True, alpha=0.3)


def plot_field(data, path):
    s = data["settings"]
    colours = Colours()
    # With exact MAP in the run, a second panel: every other controller's LE Strehl minus MAP's
    # per position (FEWHA and MAP are too close to tell apart on the Strehl axis).
    exact = next((c for label, c in controllers_of(data) if label == "MAP"), None)
    fig, axes = plt.subplots(1, 2 if exact else 1, figsize=(12.4 if exact else 6.4, 4.4),
                             squeeze=False)
    ax = axes[0][0]
    draw_field(ax, controllers_of(data), colours)
    ax.set_ylabel(f"LE Strehl at {wavelength_text(s)}")
    ax.set_xticks(s["offsets_arcsec"])
    if exact:
        ax_d = axes[0][1]
        ref = {p["offset_arcsec"]: value(p["le_strehl"]) for p in exact["field"]}
        for label, c in controllers_of(data):
            if label in ("MAP", "uncorrected"):
                continue
            xs = [p["offset_arcsec"] for p in c["field"]]
            ys = [value(p["le_strehl"]) - ref.get(p["offset_arcsec"], math.nan)
                  for p in c["field"]]
            ax_d.plot(xs, ys, "-", marker="o", ms=4, color=colours(label), label=label)
        ax_d.axhline(0, color=colours("MAP"), lw=0.8, label="MAP")
        ax_d.set_xlabel("off-axis position [arcsec]")
        ax_d.set_xticks(s["offsets_arcsec"])
        ax_d.set_ylabel(f"LE Strehl minus MAP's at {wavelength_text(s)}")
        ax_d.grid(True, alpha=0.3)
        ax_d.set_title("difference to exact MAP", fontsize=9)
    # One legend of every controller (the uncorrected reference is only in the left panel).
    handles, labels = ax.get_legend_handles_labels()
    axes[0][-1].legend(handles, labels, fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    fig.suptitle(f"LE Strehl against the off-axis position\n{settings_text(s)}; "
                 f"{machine_text(data)}", fontsize=9, y=1.04)
    save(fig, path)


def plot_run(run_dir):
    data = load(os.path.join(run_dir, "result.json"), "result")
    plot_time(data, os.path.join(run_dir, "strehl_time.png"))
    plot_field(data, os.path.join(run_dir, "strehl_field.png"))


# ------------------------------------------------------------------------------------------------
# Several runs.

def distinct(values):
    out = []
    for v in values:
        if all(abs(v - o) > 1e-12 for o in out):
            out.append(v)
    return sorted(out)


def flux_key(run):
    return run["photons"]["lgs"], run["photons"]["ngs"]


def plot_field_r0(data, path):
    runs = data["runs"]
    r0s = distinct([r["r0_m"] for r in runs])
    fluxes = sorted({flux_key(r) for r in runs}, reverse=True)
    colours = Colours()
    fig, axes = plt.subplots(len(fluxes), len(r0s), figsize=(3.6 * len(r0s), 3.3 * len(fluxes)),
                             squeeze=False, sharex=True)
    for i, flux in enumerate(fluxes):
        for j, r0 in enumerate(r0s):
            ax = axes[i][j]
            match = [r for r in runs if flux_key(r) == flux and abs(r["r0_m"] - r0) < 1e-12]
            if not match:
                ax.set_visible(False)
                continue
            run = match[0]
            draw_field(ax, [(c["label"], c) for c in run["controllers"]], colours)
            ax.set_title(f"r0 {r0:g} m, {photons_text(run['photons'])} photons", fontsize=9)
            ax.set_xticks(run["offsets_arcsec"])
            if j == 0:
                ax.set_ylabel(f"LE Strehl at {wavelength_text(run)}")
    handles, labels = axes[0][0].get_legend_handles_labels()
    fig.legend(handles, labels, fontsize=8, loc="upper left", bbox_to_anchor=(1.0, 0.95))
    first = runs[0]
    fig.suptitle(f"LE Strehl against the off-axis position for each r0\n{first['config']}, "
                 f"{first['frames']} frames; {machine_text(data)}", fontsize=9, y=1.03)
    fig.tight_layout()
    save(fig, path)


def plot_flux(data, base_dir, path):
    runs = data["runs"]
    r0s = distinct([r["r0_m"] for r in runs])
    r0 = r0s[len(r0s) // 2]
    at_r0 = sorted([r for r in runs if abs(r["r0_m"] - r0) < 1e-12], key=flux_key, reverse=True)
    colours = Colours()
    fig, (ax_t, ax_f) = plt.subplots(1, 2, figsize=(11, 4.2))
    for k, run in enumerate(at_r0):
        style = FLUX_STYLES[k % len(FLUX_STYLES)]
        suffix = f", {photons_text(run['photons'])} ph"
        draw_field(ax_f, [(c["label"], c) for c in run["controllers"]], colours, style, suffix,
                   with_uncorrected=False)
        result_path = os.path.join(base_dir, run["dir"], "result.json")
        try:
            result = load(result_path, "result")
        except (OSError, ValueError) as e:
            print(f"plot_sim.py: {e}; no time series for this run", file=sys.stderr)
            continue
        rate, warmup = run["loop_rate_hz"], run["warmup_frames"]
        for c in result["controllers"]:
            le = c["per_frame_centre"]["le_strehl"]
            t = [i / rate for i in range(len(le))]
            ys = [math.nan if i < warmup else value(v) for i, v in enumerate(le)]
            ax_t.plot(t, ys, style, color=colours(c["label"]), label=c["label"] + suffix)
    ax_t.set_xlabel("time [s]")
    ax_t.xaxis.set_major_locator(MaxNLocator(6))
    ax_t.set_ylabel(f"centre LE Strehl at {wavelength_text(at_r0[0])}")
    ax_t.grid(True, alpha=0.3)
    ax_t.set_title("centre long exposure since the warm-up", fontsize=9)
    ax_f.set_ylabel(f"LE Strehl at {wavelength_text(at_r0[0])}")
    ax_f.set_xticks(at_r0[0]["offsets_arcsec"])
    ax_f.set_title("LE Strehl against the off-axis position", fontsize=9)
    ax_f.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    fig.suptitle(f"Photon flux comparison at r0 {r0:g} m (line style per flux)\n"
                 f"{at_r0[0]['config']}, {at_r0[0]['frames']} frames; {machine_text(data)}",
                 fontsize=9, y=1.04)
    save(fig, path)


def plot_summary(base_dir):
    data = load(os.path.join(base_dir, "summary.json"), "summary")
    runs = data["runs"]
    drew = False
    if len(distinct([r["r0_m"] for r in runs])) > 1:
        plot_field_r0(data, os.path.join(base_dir, "strehl_field_r0.png"))
        drew = True
    if len({flux_key(r) for r in runs}) > 1:
        plot_flux(data, base_dir, os.path.join(base_dir, "strehl_flux.png"))
        drew = True
    if not drew:
        print("plot_sim.py: the runs share r0 and flux; no comparison plot", file=sys.stderr)


# ------------------------------------------------------------------------------------------------
# A sweep.

def sweep_value(row, name):
    p = row["parameters"]
    if name == "ls_gain":
        return value(p.get("gain"))
    return value(p.get(name))


def plot_sweep(base_dir):
    data = load(os.path.join(base_dir, "sweep.json"), "sweep")
    rows, s = data["rows"], data["settings"]
    swept = [(name, vals) for name, vals in data["swept"].items() if len(vals) > 1]
    if not swept:
        swept = [("rank", None)]
    fig, axes = plt.subplots(1, len(swept), figsize=(4.2 * len(swept), 4.0), squeeze=False,
                             sharey=True)
    for ax, (name, _) in zip(axes[0], swept):
        xs = [r["rank"] if name == "rank" else sweep_value(r, name) for r in rows]
        centre = [value(r["le_strehl_centre"]) for r in rows]
        mean = [value(r["le_strehl_field_mean"]) for r in rows]
        ax.plot(xs, centre, "o", color="tab:blue", alpha=0.45, ms=4, label="centre")
        ax.plot(xs, mean, "s", color="tab:red", alpha=0.45, ms=4, label="field mean")
        if name != "rank":
            # The best field mean at each value of this parameter (over the other parameters).
            best = {}
            for x, m, c in zip(xs, mean, centre):
                if not math.isnan(m) and (x not in best or m > best[x][0]):
                    best[x] = (m, c)
            bx = sorted(best)
            ax.plot(bx, [best[x][1] for x in bx], "-", color="tab:blue", lw=1)
            ax.plot(bx, [best[x][0] for x in bx], "-", color="tab:red", lw=1)
            positive = [x for x in bx if x > 0]
            if len(positive) == len(bx) and len(bx) > 2 and max(bx) / min(bx) >= 20:
                ax.set_xscale("log")
            if len(bx) <= 8:
                ax.set_xticks(bx)
                ax.set_xticklabels([f"{x:g}" for x in bx])
        for r, x in zip(rows, xs):
            if r["best"]:
                ax.plot([x], [value(r["le_strehl_field_mean"])], "*", color="k", ms=12,
                        label=f"best: {r['label']}")
        ax.set_xlabel(name)
        ax.grid(True, alpha=0.3)
    axes[0][0].set_ylabel(f"LE Strehl at {wavelength_text(s)}")
    axes[0][-1].legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    fig.suptitle(f"Sweep of {len(rows)} combinations (line: best over the other parameters)\n"
                 f"{settings_text(s)}; {machine_text(data)}", fontsize=9, y=1.05)
    save(fig, os.path.join(base_dir, "sweep.png"))


def plot_seeds(base_dir):
    import plot_seeds  # sim/plot_seeds.py, beside this file
    plot_seeds.plot(load(os.path.join(base_dir, "seeds.json"), "seeds"), Colours(), save,
                    os.path.join(base_dir, "strehl_field_seeds.png"))


# ------------------------------------------------------------------------------------------------

def main(argv):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("dir", help="a run directory, a directory of several runs, or a sweep's")
    ap.add_argument("--only", choices=["run", "summary", "sweep", "seeds"], help="draw only this kind")
    a = ap.parse_args(argv)
    has = {kind: os.path.exists(os.path.join(a.dir, name))
           for kind, name in (("run", "result.json"), ("summary", "summary.json"),
                              ("sweep", "sweep.json"), ("seeds", "seeds.json"))}
    if a.only:
        kinds = [a.only]
    else:
        kinds = [k for k in ("run", "summary", "sweep", "seeds") if has[k]]
        if has["sweep"] and "run" in kinds:
            kinds.remove("run")
    if not kinds:
        print(f"plot_sim.py: {a.dir} holds no result.json, summary.json or sweep.json",
              file=sys.stderr)
        return 1
    draw = {"run": plot_run, "summary": plot_summary, "sweep": plot_sweep, "seeds": plot_seeds}
    try:
        for kind in kinds:
            draw[kind](a.dir)
    except (OSError, ValueError, KeyError) as e:
        print(f"plot_sim.py: {type(e).__name__}: {e}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
