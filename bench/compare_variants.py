#!/usr/bin/env python3
"""Per kernel family, the time of one variant relative to another, from one bench_kernels run.

bench_kernels names its benchmarks <kernel>/<case>/<variant>/threads:N. This script groups the
single-thread runs by kernel family, takes each benchmark's median over repetitions, divides the
variant's time by the reference variant's benchmark by benchmark, and reports the median and the
range of those ratios per family, as a Markdown table (the README's portable-SIMD table).

    build/bench/bench_kernels --benchmark_filter='/(avx2|highway-avx2|avx512)/threads:1$' \
        --benchmark_repetitions=5 --benchmark_out=kernels.json --benchmark_out_format=json
    python3 bench/compare_variants.py kernels.json --reference avx2 --variants highway-avx2,avx512

A ratio below 1 means the variant is faster than the reference.
"""
import argparse
import json
import statistics
import sys

# bench_kernels' kernel names -> the kernel families of variants/README.md.
FAMILIES = {
    "dwt2_forward": "dwt", "dwt2_inverse": "dwt",
    "bilinear_apply": "bilinear", "bilinear_adjoint": "bilinear",
    "shack_hartmann": "shack_hartmann", "shack_hartmann_adjoint": "shack_hartmann",
    "ngs_bin": "ngs_binning", "ngs_bin_adjoint": "ngs_binning",
    "noise_weight": "noise_weight",
    "dot": "vector_ops", "axpy": "vector_ops", "xpay": "vector_ops",
    "pointwise_mult": "vector_ops", "copy": "vector_ops",
    "apply_M": "operator M", "rhs": "right-hand side", "frame": "frame",
}


def medians(report):
    """{(kernel, case, variant): median real time} of the single-thread benchmarks."""
    samples = {}
    for b in report.get("benchmarks", []):
        if b.get("run_type") == "aggregate":
            continue
        parts = b["run_name"].split("/") if "run_name" in b else b["name"].split("/")
        if len(parts) < 4 or parts[3] != "threads:1":
            continue
        samples.setdefault((parts[0], parts[1], parts[2]), []).append(b["real_time"])
    return {key: statistics.median(v) for key, v in samples.items()}


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("json", help="bench_kernels --benchmark_out JSON")
    ap.add_argument("--reference", default="avx2", help="variant the others are divided by")
    ap.add_argument("--variants", default="highway-avx2,avx512",
                    help="comma-separated variants to compare")
    a = ap.parse_args()
    try:
        with open(a.json) as f:
            report = json.load(f)
    except (OSError, ValueError) as e:
        sys.exit(f"compare_variants: cannot read {a.json}: {e}")
    times = medians(report)
    variants = [v for v in a.variants.split(",") if v]
    ratios = {}  # (family, variant) -> [ratios]
    for (kernel, case, variant), t in times.items():
        if variant not in variants:
            continue
        ref = times.get((kernel, case, a.reference))
        family = FAMILIES.get(kernel)
        if ref is None or family is None or ref <= 0:
            continue
        ratios.setdefault((family, variant), []).append(t / ref)
    if not ratios:
        sys.exit(f"compare_variants: no single-thread benchmark of {a.variants} with a "
                 f"{a.reference} counterpart in {a.json}")
    order = list(dict.fromkeys(FAMILIES.values()))
    print(f"| family | " + " | ".join(f"{v} / {a.reference}" for v in variants) + " |")
    print("|---|" + "---|" * len(variants))
    for family in order:
        cells = []
        for v in variants:
            r = ratios.get((family, v))
            if not r:
                cells.append("-")
            elif len(r) == 1:
                cells.append(f"{r[0]:.2f}")
            else:
                cells.append(f"{statistics.median(r):.2f} ({min(r):.2f}-{max(r):.2f}, {len(r)})")
        if any(c != "-" for c in cells):
            print(f"| {family} | " + " | ".join(cells) + " |")
    ctx = report.get("context", {})
    print(f"\nmedian time ratio per family (range over its benchmarks, count); "
          f"< 1: faster than {a.reference}. {ctx.get('host_name', '?')}, "
          f"{ctx.get('num_cpus', '?')} CPUs, load average {ctx.get('load_avg', '?')}, "
          f"{ctx.get('date', '?')}")


if __name__ == "__main__":
    main()
