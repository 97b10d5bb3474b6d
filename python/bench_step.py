#!/usr/bin/env python3
"""Per-frame cost that fewha.Reconstructor.step() adds over its C++ frame call, paired per frame.

Every frame is timed twice in this one process: around the whole step() call with
time.perf_counter_ns (outer), and by the module around exactly the C++ reconstruct_frame call,
inside the region where the GIL is released (Reconstructor.last_frame_seconds, inner). The
binding's added cost of that frame is outer - inner: argument checks, buffer access, the GIL
release and re-acquisition, the lock, the result array and the return. Because both clocks read
the same frame, load elsewhere on the machine cancels out except where it lands in the added
part itself, which the tail percentiles show.

Three ways of calling are interleaved frame by frame (their order rotating), so that all see the
same machine conditions: step(slopes), which allocates the commands array (and frees the previous
frame's), and step(slopes, out=out) and step(slopes, out), which write into the caller's array
(the keyword costs pybind11 a slower argument match).

  PYTHONPATH=build/python python3 python/bench_step.py --config maory --variant avx2

The result (the machine record and the statistics, JSON) goes to --out, by default
fewha-results/<short host name>/python_step_overhead_<config>.json in the current directory.
"""
import argparse
import datetime
import json
import os
import pathlib
import platform
import socket
import sys
import time

import numpy as np

import fewha

TARGET_ADDED_US = 5.0  # what the binding may add per frame on MAORY (median)
CALLS = ("step(slopes)", "step(slopes, out=out)", "step(slopes, out)")


def cpu_record():
    """CPU model, physical cores and hardware threads from /proc/cpuinfo (Linux)."""
    model, cores = platform.processor() or "unknown", set()
    try:
        entry = {}
        for line in pathlib.Path("/proc/cpuinfo").read_text().splitlines() + [""]:
            if ":" in line:
                key, value = (s.strip() for s in line.split(":", 1))
                entry[key] = value
                if key == "model name":
                    model = value
            elif entry:
                cores.add((entry.get("physical id"), entry.get("core id", len(cores))))
                entry = {}
    except OSError:
        pass
    return {"cpu_model": model, "physical_cores": len(cores) or None,
            "hardware_threads": os.cpu_count(), "allowed_cores": len(os.sched_getaffinity(0))}


def machine_record(argv):
    """Where and with what the numbers were taken; the end load average is added at the end."""
    record = {"program": "python/bench_step.py", "command_line": " ".join(argv),
              "host": socket.gethostname().split(".")[0],
              "date_utc": datetime.datetime.now(datetime.timezone.utc)
                                  .strftime("%Y-%m-%dT%H:%M:%SZ"),
              "load_average_start": list(os.getloadavg())}
    record.update(cpu_record())
    build = fewha.build_info()
    record.update({"fewha_version": build["version"], "compiler": build["compiler"],
                   "build_type": build["build_type"], "flags": build["flags"],
                   "commit": build["commit"], "commit_dirty": build["commit_dirty"],
                   "python": platform.python_version(),
                   "python_implementation": platform.python_implementation(),
                   "numpy": np.__version__, "platform": platform.platform()})
    return record


def timer_cost_ns(pairs=20000):
    """Two back-to-back perf_counter_ns calls: the outer clock's own share of every outer time."""
    clock = time.perf_counter_ns
    d = np.empty(pairs, dtype=np.int64)
    for i in range(pairs):
        t0 = clock()
        t1 = clock()
        d[i] = t1 - t0
    return {"median_ns": float(np.median(d)), "min_ns": int(d.min()),
            "p99_ns": float(np.percentile(d, 99))}


def paired_frames(rec, slopes, out, frames, warmup):
    """outer (ns) and inner (s) of every timed frame, per call; every call steps each frame."""
    clock, step = time.perf_counter_ns, rec.step
    outer = {c: np.empty(frames, dtype=np.int64) for c in CALLS}
    inner = {c: np.empty(frames) for c in CALLS}
    commands = None
    for f in range(warmup + frames):
        k = f % len(CALLS)
        for call in CALLS[k:] + CALLS[:k]:
            if call == CALLS[0]:
                t0 = clock()
                commands = step(slopes)
                t1 = clock()
            elif call == CALLS[1]:
                t0 = clock()
                step(slopes, out=out)
                t1 = clock()
            else:
                t0 = clock()
                step(slopes, out)
                t1 = clock()
            if f >= warmup:
                outer[call][f - warmup] = t1 - t0
                inner[call][f - warmup] = rec.last_frame_seconds
    del commands
    return outer, inner


def statistics(outer_ns, inner_s):
    """Added time (us) per frame: median, p90, p99, mean, min, max; inner and outer medians."""
    inner_us = inner_s * 1e6
    added = outer_ns / 1e3 - inner_us
    p50, p90, p99 = np.percentile(added, [50, 90, 99])
    return {"added_us": {"median": float(p50), "p90": float(p90), "p99": float(p99),
                         "mean": float(added.mean()), "min": float(added.min()),
                         "max": float(added.max())},
            "inner_us": {"median": float(np.median(inner_us)), "min": float(inner_us.min())},
            "outer_us": {"median": float(np.median(outer_ns / 1e3))},
            "within_target": bool(p50 <= TARGET_ADDED_US)}


def parse_args(argv):
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--config", default="maory",
                   help="shipped configuration name or TOML file (default maory)")
    p.add_argument("--variant", default="scalar", help="kernel variant (default scalar)")
    p.add_argument("--threads", type=int, default=1, help="OpenMP threads (default 1)")
    p.add_argument("--frames", type=int, default=2000,
                   help="timed frames per call; each of the three calls steps every frame (default 2000)")
    p.add_argument("--warmup", type=int, default=100,
                   help="untimed frames first (default 100)")
    p.add_argument("--seed", type=int, default=1, help="seed of the slopes (default 1)")
    p.add_argument("--out", help="result file (JSON; default fewha-results/<short host name>/"
                                 "python_step_overhead_<config>.json in the current directory)")
    a = p.parse_args(argv)
    if a.frames < 1 or a.warmup < 0 or a.threads < 1:
        p.error("--frames must be >= 1, --warmup >= 0 and --threads >= 1")
    return a


def main(argv):
    a = parse_args(argv[1:])
    record = machine_record(argv)
    out_path = pathlib.Path(a.out) if a.out else (
        pathlib.Path("fewha-results") / record["host"] /
        f"python_step_overhead_{pathlib.Path(a.config).stem}.json")
    out_path.parent.mkdir(parents=True, exist_ok=True)  # fail before measuring, not after
    rec = fewha.Reconstructor(a.config, variant=a.variant, threads=a.threads)
    rng = np.random.default_rng(a.seed)
    slopes = (0.1 * rng.standard_normal(rec.system.n_slopes)).astype(np.float32)
    out = np.empty(rec.system.n_actuators, dtype=np.float32)
    timer = timer_cost_ns()
    outer, inner = paired_frames(rec, slopes, out, a.frames, a.warmup)
    record["load_average_end"] = list(os.getloadavg())
    result = {"schema": "fewha-python-step-overhead", "schema_version": 1, "machine": record,
              "config": rec.system.config.name, "variant": rec.variant, "threads": rec.threads,
              "frames": a.frames, "warmup": a.warmup, "n_slopes": rec.system.n_slopes,
              "n_actuators": rec.system.n_actuators, "target_added_us": TARGET_ADDED_US,
              "timer_pair": timer,
              "calls": {c: statistics(outer[c], inner[c]) for c in CALLS}}
    out_path.write_text(json.dumps(result, indent=2) + "\n")

    print(f"config {result['config']}, variant {result['variant']}, {result['threads']} threads, "
          f"{a.frames} frames per call after {a.warmup}; load average "
          f"{record['load_average_start'][0]:.2f} -> {record['load_average_end'][0]:.2f}")
    print(f"  timer pair (two perf_counter_ns calls): median {timer['median_ns']:.0f} ns")
    for call, s in result["calls"].items():
        d = s["added_us"]
        print(f"  {call:<22} added: median {d['median']:6.2f}  p90 {d['p90']:6.2f}  "
              f"p99 {d['p99']:7.2f}  mean {d['mean']:6.2f} us   "
              f"(C++ frame median {s['inner_us']['median']:.1f} us)")
    print(f"  target: median added <= {TARGET_ADDED_US:g} us per frame; written to {out_path}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
