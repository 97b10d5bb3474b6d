#!/usr/bin/env python3
"""Per-frame overhead of fewha.Reconstructor.step() over the C++ reconstruct_frame call.

Runs the same frames (same seeded slopes, variant, threads, configuration) through the C++
program bench_step_cpp and through the Python module, and prints both per-frame minimum and
median and their differences in microseconds. Run on an idle machine: the difference of two
timings is only as good as the quieter of them (the minimum is the robust figure).

  PYTHONPATH=build/python python3 python/bench_step.py --cpp build/python/bench_step_cpp

The slopes are drawn the way bench_step_cpp draws them only in distribution (NumPy's generator
differs from std::mt19937); the frame cost does not depend on the values.
"""
import argparse
import json
import subprocess
import time

import numpy as np

import fewha


def python_times(config, variant, threads, frames, warmup, seed):
    rec = fewha.Reconstructor(config, variant=variant, threads=threads)
    rng = np.random.default_rng(seed)
    slopes = (0.1 * rng.standard_normal(rec.system.n_slopes)).astype(np.float32)
    out = np.empty(rec.system.n_actuators, dtype=np.float32)
    us = []
    for f in range(warmup + frames):
        t0 = time.perf_counter()
        rec.step(slopes, out=out)
        t = (time.perf_counter() - t0) * 1e6
        if f >= warmup:
            us.append(t)
    us.sort()
    return us[0], us[len(us) // 2]


def main():
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--cpp", required=True, help="path of bench_step_cpp (build/python/)")
    p.add_argument("--config", default="maory", help="configuration (default maory)")
    p.add_argument("--variant", default="scalar", help="kernel variant (default scalar)")
    p.add_argument("--threads", type=int, default=1, help="OpenMP threads (default 1)")
    p.add_argument("--frames", type=int, default=200, help="timed frames (default 200)")
    p.add_argument("--warmup", type=int, default=20, help="untimed frames first (default 20)")
    a = p.parse_args()
    cpp = json.loads(subprocess.run(
        [a.cpp, "--config", a.config, "--variant", a.variant, "--threads", str(a.threads),
         "--frames", str(a.frames), "--warmup", str(a.warmup)],
        check=True, capture_output=True, text=True).stdout)
    py_min, py_median = python_times(a.config, a.variant, a.threads, a.frames, a.warmup, 1)
    print(f"config {a.config}, variant {a.variant}, {a.threads} threads, {a.frames} frames")
    print(f"  C++    min {cpp['min_us']:10.1f} us   median {cpp['median_us']:10.1f} us")
    print(f"  Python min {py_min:10.1f} us   median {py_median:10.1f} us")
    print(f"  step() overhead: min {py_min - cpp['min_us']:+.1f} us, "
          f"median {py_median - cpp['median_us']:+.1f} us per frame")


if __name__ == "__main__":
    main()
