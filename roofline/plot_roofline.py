#!/usr/bin/python3
"""Roofline plot of a fewha_roofline_report JSON (log-log): the float32 peaks and the triad
bandwidth of each memory level (solid: 1 thread, dashed: all threads), and one labelled point per
kernel x variant (operators and the frame drawn larger, with a black edge).

    /usr/bin/python3 roofline/plot_roofline.py fewha-results/<host>/roofline_report_maory.json out.png
"""
import json
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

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
MARKERS = {"scalar": "o", "openmp": "s", "avx2": "^", "hybrid": "D"}
COLORS = {"scalar": "tab:gray", "openmp": "tab:blue", "avx2": "tab:red", "hybrid": "tab:purple"}
LEVEL_COLORS = {"L1": "tab:green", "L1d": "tab:green", "L2": "tab:olive", "L3": "tab:orange",
                "DRAM": "tab:brown"}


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
    xs = [1e-3, 3e1]
    peaks = {k[5:]: v for k, v in roofs.items() if k.startswith("peak ")}
    top = max(max(v["1"], v["all"]) for v in peaks.values())
    for isa, v in peaks.items():
        for key, style in (("1", "-"), ("all", "--")):
            ax.plot(xs, [v[key]] * 2, style, color="black", lw=0.8, alpha=0.6)
        ax.text(xs[1], v["1"], " peak %s %.0f (%d thr: %.0f)" % (isa, v["1"], threads, v["all"]),
                fontsize=7, va="center", ha="left")
    levels = [(name[6:], v) for name, v in roofs.items() if name.startswith("triad ")]
    order = {"L1": 0, "L1d": 0, "L2": 1, "L3": 2, "DRAM": 3}
    levels.sort(key=lambda lv: order.get(lv[0], 9))
    for i, (level, v) in enumerate(levels):
        color = LEVEL_COLORS.get(level, "tab:cyan")
        for key, style in (("1", "-"), ("all", "--")):
            bw = v[key]
            if bw <= 0:
                continue
            ax.plot([xs[0], top / bw], [bw * xs[0], top], style, color=color, lw=1.0)
        if v["1"] <= 0:
            continue
        # labels stacked upwards along their own line, clear of each other
        y_label = top / 60 * 2.5 ** (i - len(levels) + 1)
        x_label = max(xs[0] * 1.1, y_label / v["1"])
        ax.text(x_label * 1.15, v["1"] * x_label, "%s %.0f GB/s (%d thr: %.0f)"
                % (level, v["1"], threads, v["all"]), fontsize=7, color=color, ha="left",
                va="top")
    for p in r["points"]:
        variant = p["variant"]
        composite = p.get("composite", False)
        ax.scatter(p["intensity"], p["GFLOPs"], marker=MARKERS.get(variant, "x"),
                   color=COLORS.get(variant, "k"), s=70 if composite else 22,
                   edgecolors="black" if composite else "none", zorder=3,
                   label="%s (%d thr)" % (variant, p["threads"]))
        ax.annotate(label(p), (p["intensity"], p["GFLOPs"]), fontsize=6,
                    xytext=(3, 2), textcoords="offset points")
    handles, labels = ax.get_legend_handles_labels()
    seen = {}
    for h, lab in zip(handles, labels):
        seen.setdefault(lab, h)
    ax.legend(seen.values(), seen.keys(), fontsize=8, loc="lower right")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlim(xs[0], xs[1] * 40)
    lows = [p["GFLOPs"] for p in r["points"] if p["GFLOPs"] > 0]
    ax.set_ylim(min(lows + [0.1]) / 3, top * 3)
    ax.set_xlabel("arithmetic intensity (FLOP / compulsory byte, float32)")
    ax.set_ylabel("GFLOP/s")
    m = r["machine"]
    ax.set_title("FEWHA kernels at %s size on %s (%s, %d cores), commit %s\n"
                 "roofs: solid 1 thread, dashed %d threads; large markers: operators and frame"
                 % (r["config"], m["host"], m["cpu_model"], m["physical_cores"], m["commit"],
                    threads), fontsize=9)
    ax.grid(True, which="both", alpha=0.2)
    fig.tight_layout()
    fig.savefig(png_path, dpi=130)


if __name__ == "__main__":
    if len(sys.argv) != 3:
        sys.exit("usage: plot_roofline.py REPORT.json OUT.png")
    main(sys.argv[1], sys.argv[2])
