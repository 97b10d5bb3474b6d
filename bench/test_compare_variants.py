#!/usr/bin/env python3
"""compare_variants.py on a synthetic bench_kernels report: ratios per family, medians over
repetitions, and a clear error when nothing matches."""
import json
import os
import subprocess
import sys
import tempfile

HERE = os.path.dirname(os.path.abspath(__file__))


def bench(name, t):
    return {"name": name, "run_name": name, "run_type": "iteration", "real_time": t}


def run(report, *args):
    with tempfile.NamedTemporaryFile("w", suffix=".json", delete=False) as f:
        json.dump(report, f)
    try:
        return subprocess.run([sys.executable, os.path.join(HERE, "compare_variants.py"), f.name,
                               *args], capture_output=True, text=True)
    finally:
        os.unlink(f.name)


def main():
    report = {"context": {"host_name": "h", "num_cpus": 2}, "benchmarks": [
        bench("dot/46056/avx2/threads:1", 10.0), bench("dot/46056/avx2/threads:1", 12.0),
        bench("dot/46056/avx512/threads:1", 5.0), bench("dot/46056/avx512/threads:1", 7.0),
        bench("dwt2_forward/128/avx2/threads:1", 4.0), bench("dwt2_forward/128/avx512/threads:1", 2.0),
        bench("dwt2_inverse/128/avx2/threads:1", 4.0), bench("dwt2_inverse/128/avx512/threads:1", 4.0),
        bench("dot/46056/openmp/threads:2/real_time", 1.0),
    ]}
    out = run(report, "--reference", "avx2", "--variants", "avx512")
    assert out.returncode == 0, out.stderr
    rows = {line.split("|")[1].strip(): line.split("|")[2].strip()
            for line in out.stdout.splitlines() if line.startswith("| ") and "---" not in line}
    assert rows["vector_ops"] == "0.55", rows  # median 6 / median 11
    assert rows["dwt"] == "0.75 (0.50-1.00, 2)", rows
    bad = run({"benchmarks": []}, "--variants", "avx512")
    assert bad.returncode != 0 and "no single-thread benchmark" in bad.stderr, bad
    print("compare_variants: ok")


if __name__ == "__main__":
    main()
