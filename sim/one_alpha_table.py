#!/usr/bin/env python3
"""One alpha across flux (docs/simulation.md): the model-error sweeps against the photon-only
sweeps of `fewha sim sweep --seeds N`, paired over the seeds.

Each sweep directory holds seed_<k>/sweep.csv (one row per controller). Two sweeps with the same
--seeds and --frames run on the same atmosphere and noise per seed, so their controllers can be
paired across the sweeps. For each flux the table ranks every controller of both noise models by
the mean field-mean LE Strehl and gives its paired difference to the best one, with the 95 %
Student t interval over the seeds.

  sim/one_alpha_table.py --flux 10000 ME_HIGH PHOTON_HIGH --flux 500 ME_LOW PHOTON_LOW --out T.md
"""
import argparse
import csv
import math
import pathlib
import sys

# 0.975 quantiles of Student's t for 1..30 degrees of freedom (the 95 % two-sided interval).
T975 = [12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179,
        2.160, 2.145, 2.131, 2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064,
        2.060, 2.056, 2.052, 2.048, 2.045, 2.042]
POSITIONS = ["le_strehl_0arcsec", "le_strehl_10arcsec", "le_strehl_20arcsec", "le_strehl_30arcsec"]
FIELD = "le_strehl_field_mean"


def load_sweep(directory):
    """{alpha: {seed: {column: value}}} of one sweep directory; exits with a message if it is not one."""
    d = pathlib.Path(directory)
    seeds = sorted(d.glob("seed_*/sweep.csv"))
    if not seeds:
        sys.exit(f"one_alpha_table: {d} has no seed_<k>/sweep.csv (run fewha sim sweep --seeds N)")
    out = {}
    for path in seeds:
        k = int(path.parent.name.split("_")[1])
        with open(path) as f:
            for row in csv.DictReader(f):
                if row.get("kind") != "fewha":
                    continue
                out.setdefault(float(row["alpha"]), {})[k] = {
                    c: float(row[c]) for c in [FIELD] + POSITIONS}
    return out


def interval(values):
    """Mean and the half-width of its 95 % Student t interval."""
    n = len(values)
    mean = sum(values) / n
    if n < 2:
        return mean, math.nan
    sd = math.sqrt(sum((v - mean) ** 2 for v in values) / (n - 1))
    t = T975[n - 2] if n - 1 <= len(T975) else 1.96
    return mean, t * sd / math.sqrt(n)


def flux_table(photons, model_error_dir, photon_dir):
    controllers = {("model error", a): v for a, v in load_sweep(model_error_dir).items()}
    controllers.update({("photon only", a): v for a, v in load_sweep(photon_dir).items()})
    seeds = sorted(set.intersection(*[set(v) for v in controllers.values()]))
    if len(seeds) < 2:
        sys.exit(f"one_alpha_table: fewer than 2 seeds common to {model_error_dir} and {photon_dir}")
    mean = {k: interval([v[s][FIELD] for s in seeds])[0] for k, v in controllers.items()}
    best = max(mean, key=mean.get)
    lines = [f"### {photons:g} photons: best {best[0]}, alpha {best[1]:g} ({len(seeds)} seeds)", "",
             "| noise model | alpha | field mean | - best (paired) | 0\" | 10\" | 20\" | 30\" |",
             "|---|---|---|---|---|---|---|---|"]
    for k in sorted(controllers, key=lambda k: (k[0], k[1])):
        v = controllers[k]
        d, h = interval([v[s][FIELD] - controllers[best][s][FIELD] for s in seeds])
        gap = "-" if k == best else f"{d:+.4f} ± {h:.4f}"
        pos = " | ".join(f"{interval([v[s][c] for s in seeds])[0]:.3f}" for c in POSITIONS)
        lines.append(f"| {k[0]} | {k[1]:g} | {mean[k]:.4f} | {gap} | {pos} |")
    return lines


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--flux", nargs=3, action="append", required=True,
                   metavar=("PHOTONS", "MODEL_ERROR_SWEEP", "PHOTON_ONLY_SWEEP"),
                   help="photons per subaperture and the two sweep directories at that flux")
    p.add_argument("--out", required=True, help="Markdown file to write")
    a = p.parse_args()
    lines = ["Field-mean LE Strehl, mean over the seeds; the difference to each flux's best "
             "controller is paired over the seeds (mean ± the 95 % Student t half-width).", ""]
    for photons, me, ph in a.flux:
        lines += flux_table(float(photons), me, ph) + [""]
    pathlib.Path(a.out).write_text("\n".join(lines))
    print("\n".join(lines))


if __name__ == "__main__":
    main()
