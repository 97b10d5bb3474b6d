#!/usr/bin/python3
"""Roofline plot of a fewha_roofline_report JSON (log-log): the float32 peaks and the bandwidth
roof of each memory level (solid: 1 thread, dashed: all threads), and one point per kernel x
variant (operators and the frame drawn larger, with a black edge), numbered per kernel with the
key beside the plot.

    /usr/bin/python3 roofline/plot_roofline.py fewha-results/<host>/roofline_report_maory.json out.png
"""
import json
import os
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "plotting"))
import plot_style  # noqa: E402  (the colours shared by every plot)

SHORT = {
    "dwt2_forward": "W",
    "dwt2_inverse": "W^-1",
    "bilinear_apply_add": "P",
    "bilinear_adjoint_add": "P^T",
    "shack_hartmann": "G",
    "shack_hartmann_adjoint": "G^T",
    "ngs_bin": "B",
    "ngs_bin_adjoint": "B^T",
    "noise_weight": "C^-1",
    "dot": "dot",
    "axpy": "axpy",
    "xpay": "xpay",
    "pointwise_mult": "J^-1 r",
    "copy": "copy",
    "apply_M": "M",
    "rhs": "b",
    "frame": "frame",
}


def label(p):
    name = SHORT.get(p["kernel"], p["kernel"])
    size = p["size"]
    if p["kernel"].startswith("dwt2"):
        name += " " + size.split("^")[0]
    elif p["kernel"].startswith("bilinear"):
        name += " " + size.split(" (")[0].split(" x ")[1].replace("layer ", "L")
    return name


def main(report_path, png_path):
    with open(report_path) as f:
        r = json.load(f)
    roofs = r["roofs_summary"]
    threads = r["threads"]
    fig, ax = plt.subplots(figsize=(11, 7.5))
    intensities = [p["intensity"] for p in r["points"] if p["intensity"] > 0]
    xs = [min(intensities + [1.0]) / 3, max(intensities + [1.0]) * 3]
    peaks = {k[5:]: v for k, v in roofs.items() if k.startswith("peak ")}
    top = max(max(v["1"], v["all"]) for v in peaks.values())
    for isa, v in peaks.items():
        for key, style in (("1", "-"), ("all", "--")):
            ax.plot(xs, [v[key]] * 2, style, color="black", lw=0.8, alpha=0.6)
        ax.text(xs[1], v["1"], " peak %s %.0f (%d thr: %.0f)" % (isa, v["1"], threads, v["all"]),
                fontsize=7, va="center", ha="left")
    # The level roofs the kernels are held against ("roof L1": highest bandwidth kernel), or the
    # triad of reports written before them.
    prefix = "roof " if any(k.startswith("roof ") for k in roofs) else "triad "
    # "roof L1" is the default (avx2) roof, "roof L1 avx512" the one measured with 512-bit loads
    # and stores that the avx512 variants are held against: drawn dotted, one thread only.
    levels = [(name[len(prefix):], v) for name, v in roofs.items() if name.startswith(prefix)]
    order = {"L1": 0, "L1d": 0, "L2": 1, "L3": 2, "DRAM": 3}
    levels.sort(key=lambda lv: (order.get(lv[0].split()[0], 9), lv[0]))
    roof_handles = []  # memory roofs in their own legend: text along the lines covered points
    for name, v in levels:
        level, isa = (name.split() + [""])[:2]
        color = plot_style.level_colour(level)
        keys = (("1", ":"),) if isa else (("1", "-"), ("all", "--"))
        for key, style in keys:
            bw = v[key]
            if bw <= 0:
                continue
            line, = ax.plot([xs[0], top / bw], [bw * xs[0], top], style, color=color, lw=1.0)
            if key == "1":
                line.set_label("%s %.0f GB/s (%d thr: %.0f)" % (name, v["1"], threads, v["all"])
                               if not isa else "%s %.0f GB/s (1 thr)" % (name, v["1"]))
                roof_handles.append(line)
    for p in r["points"]:
        variant = p["variant"]
        composite = p.get("composite", False)
        ax.scatter(p["intensity"], p["GFLOPs"], marker=plot_style.variant_marker(variant),
                   color=plot_style.variant_colour(variant), s=70 if composite else 22,
                   edgecolors="black" if composite else "none", zorder=3,
                   label="%s (%d thr)" % (variant, p["threads"]))
    handles, labels = ax.get_legend_handles_labels()
    seen = {}
    for h, lab in zip(handles, labels):
        if h not in roof_handles:
            seen.setdefault(lab, h)
    roof_legend = ax.legend(roof_handles, [h.get_label() for h in roof_handles], fontsize=7,
                            loc="upper left", title="bandwidth roofs (dotted: avx512)", title_fontsize=7)
    ax.add_artist(roof_legend)
    ax.legend(seen.values(), seen.keys(), fontsize=8, loc="lower right")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlim(xs[0], xs[1] * 12)  # room right of the roofs for the peak labels
    lows = [p["GFLOPs"] for p in r["points"] if p["GFLOPs"] > 0]
    ax.set_ylim((min(lows) if lows else 0.1) / 2, top * 2.5)  # the points and the roofs
    ax.set_xlabel("arithmetic intensity (FLOP / compulsory byte, float32)")
    ax.set_ylabel("GFLOP/s")
    m = r["machine"]
    ax.set_title("FEWHA kernels at %s size on %s (%s, %d cores), commit %s\n"
                 "roofs: solid 1 thread, dashed %d threads; large markers: operators and frame"
                 % (r["config"], m["host"], m["cpu_model"], m["physical_cores"], m["commit"],
                    threads), fontsize=9)
    ax.grid(True, which="both", alpha=0.2)
    fig.tight_layout(rect=(0, 0, 0.9, 1))
    number_kernels(fig, ax, r["points"])
    fig.savefig(png_path, dpi=130)


def number_kernels(fig, ax, points):
    """A numbered key instead of a text label per point (those overlapped): every variant of a
    kernel has the same intensity, so each kernel gets one number, above its highest point; a
    number that would cover another one moves up. Call after the layout is final."""
    kernels, best = [], {}
    for p in points:
        lab = label(p)
        if lab not in kernels:
            kernels.append(lab)
        if p["GFLOPs"] > 0 and (lab not in best or p["GFLOPs"] > best[lab]["GFLOPs"]):
            best[lab] = p
    number = {lab: i + 1 for i, lab in enumerate(kernels)}
    to_points = 72.0 / fig.dpi
    def in_points(p):
        return tuple(v * to_points for v in ax.transData.transform((p["intensity"], p["GFLOPs"])))

    # Markers are obstacles too, so that a number never hides another kernel's point.
    markers = [in_points(p) for p in points if p["GFLOPs"] > 0 and p["intensity"] > 0]
    placed = []  # label centres, in points
    for lab in sorted(best, key=lambda k: best[k]["GFLOPs"]):
        x, y = best[lab]["intensity"], best[lab]["GFLOPs"]
        px, py = in_points(best[lab])
        ly = py + 9
        # two-digit numbers at fontsize 7 are about 8 points wide and 7 high
        while (any(abs(px - qx) < 14 and abs(ly - qy) < 9 for qx, qy in placed) or
               any(abs(px - qx) < 10 and abs(ly - qy) < 9 for qx, qy in markers)):
            ly += 3
        placed.append((px, ly))
        ax.annotate(str(number[lab]), (x, y), fontsize=7, fontweight="bold", ha="center",
                    va="center", xytext=(0, ly - py), textcoords="offset points", zorder=4)
    fig.text(0.905, 0.5, "\n".join("%2d  %s" % (number[lab], lab) for lab in kernels),
             fontsize=7, family="monospace", va="center", ha="left")


if __name__ == "__main__":
    if len(sys.argv) != 3:
        sys.exit("usage: plot_roofline.py REPORT.json OUT.png")
    main(sys.argv[1], sys.argv[2])
