"""Reconstructor.step()'s own timing of its C++ frame call, its out= forms, and the per-frame
overhead benchmark (python/bench_step.py) run on the tiny configuration."""
import json
import math
import pathlib
import socket
import subprocess
import sys
import time

import numpy as np
import pytest

import fewha

BENCH = pathlib.Path(__file__).resolve().parents[2] / "python" / "bench_step.py"


def test_last_frame_seconds_is_the_cpp_call_inside_step(tiny):
    rec = fewha.Reconstructor("tiny", threads=1)
    assert rec.last_frame_seconds is None  # no frame yet
    s = np.full(tiny.n_slopes, 0.01, np.float32)
    for _ in range(5):
        t0 = time.perf_counter_ns()
        rec.step(s)
        outer = (time.perf_counter_ns() - t0) * 1e-9
        inner = rec.last_frame_seconds
        assert isinstance(inner, float)
        assert 0 < inner < outer
    with pytest.raises(AttributeError):
        rec.last_frame_seconds = 1.0
    # A frame that raises leaves the last successful frame's time.
    with pytest.raises(ValueError, match="not finite"):
        rec.step(np.full(tiny.n_slopes, np.nan, np.float32))
    assert rec.last_frame_seconds == inner


def test_step_out_forms_give_the_new_arrays_commands(tiny, rng):
    frames = (0.05 * rng.standard_normal((3, tiny.n_slopes))).astype(np.float32)
    recs = [fewha.Reconstructor("tiny", threads=1) for _ in range(3)]
    out_kw = np.empty(tiny.n_actuators, np.float32)
    out_pos = np.empty(tiny.n_actuators, np.float32)
    for s in frames:
        new = recs[0].step(s)
        assert recs[1].step(s, out=out_kw) is out_kw
        assert recs[2].step(s, out_pos) is out_pos
        np.testing.assert_array_equal(out_kw, new)
        np.testing.assert_array_equal(out_pos, new)


def test_step_out_is_checked(tiny):
    rec = fewha.Reconstructor("tiny", threads=1)
    s = np.zeros(tiny.n_slopes, np.float32)
    with pytest.raises(TypeError, match="out must be float32, got float64"):
        rec.step(s, out=np.empty(tiny.n_actuators))
    with pytest.raises(ValueError, match=r"out: expected shape \(%d,\), got \(3,\)"
                       % tiny.n_actuators):
        rec.step(s, out=np.empty(3, np.float32))
    with pytest.raises(ValueError, match="out must be C-contiguous"):
        rec.step(s, out=np.empty(2 * tiny.n_actuators, np.float32)[::2])
    assert rec.last_frame_seconds is None  # refused before any frame ran


def test_build_info_names_compiler_flags_and_commit():
    info = fewha.build_info()
    assert info["version"] == fewha.__version__
    assert info["compiler"].split()[0] in ("GCC", "Clang", "AppleClang", "IntelLLVM")
    assert isinstance(info["flags"], str) and isinstance(info["build_type"], str)
    assert info["commit"] and isinstance(info["commit_dirty"], bool)


def run_bench(cwd, *args):
    return subprocess.run([sys.executable, str(BENCH), "--config", "tiny", *map(str, args)],
                          cwd=cwd, capture_output=True, text=True)


def test_bench_step_writes_a_well_formed_result(tmp):
    run = run_bench(tmp, "--frames", 40, "--warmup", 3, "--out", tmp / "r" / "step.json")
    assert run.returncode == 0, run.stderr
    result = json.loads((tmp / "r" / "step.json").read_text())
    assert result["schema"] == "fewha-python-step-overhead" and result["schema_version"] == 1
    assert (result["config"], result["frames"], result["warmup"]) == ("tiny", 40, 3)
    m = result["machine"]
    for key in ("cpu_model", "physical_cores", "hardware_threads", "allowed_cores", "compiler",
                "flags", "commit", "commit_dirty", "python", "numpy", "date_utc"):
        assert key in m, key
    assert m["numpy"] == np.__version__ and m["python"] == ".".join(map(str, sys.version_info[:3]))
    assert len(m["load_average_start"]) == 3 and len(m["load_average_end"]) == 3
    assert result["timer_pair"]["median_ns"] > 0
    assert set(result["calls"]) == {"step(slopes)", "step(slopes, out=out)", "step(slopes, out)"}
    for call, s in result["calls"].items():
        a = s["added_us"]
        assert all(math.isfinite(v) for v in a.values()), call
        # The C++ interval lies inside the outer one, on the same monotonic clock.
        assert 0 < a["min"] <= a["median"] <= a["p90"] <= a["p99"] <= a["max"], call
        assert a["min"] <= a["mean"] <= a["max"], call
        assert 0 < s["inner_us"]["median"] < s["outer_us"]["median"], call
    assert "step(slopes, out)" in run.stdout and "added: median" in run.stdout


def test_bench_step_defaults_to_the_results_dir_of_the_current_directory(tmp):
    run = run_bench(tmp, "--frames", 2, "--warmup", 0)
    assert run.returncode == 0, run.stderr
    host = socket.gethostname().split(".")[0]
    assert (tmp / "fewha-results" / host / "python_step_overhead_tiny.json").is_file()


def test_bench_step_refuses_bad_options(tmp):
    run = run_bench(tmp, "--frames", 0)
    assert run.returncode == 2 and "--frames must be >= 1" in run.stderr
    assert not (tmp / "fewha-results").exists()
