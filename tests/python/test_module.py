"""The fewha Python module against the fewha program, PyWavelets and its own promises."""
import threading
import warnings

import numpy as np
import pytest
import pywt

import fewha
from conftest import read_fits, run_cli, write_fits


def test_configurations_and_sizes(tiny):
    assert "maory" in fewha.shipped_configs() and "tiny" in fewha.shipped_configs()
    cfg = fewha.Config("tiny")
    assert cfg.name == "tiny"
    again = fewha.Config.from_toml(cfg.toml(), "dumped")
    assert again.toml() == cfg.toml()
    assert tiny.n_sub == 8 and tiny.pupil_n == 9
    assert tiny.n_slopes == sum(w["n_slopes"] for w in tiny.wfs)
    assert tiny.n_actuators == sum(d["n_act"] ** 2 for d in tiny.dms)
    assert tiny.n_coeffs == sum(l["n"] ** 2 for l in tiny.layers)
    assert [w["label"] for w in tiny.wfs][:1] == ["LGS1"]
    # MAORY: 0.5 m subapertures, 1 arcsec of tilt is 30.46 rad of 500 nm phase difference.
    assert fewha.Config("maory").slope_rad_per_arcsec == pytest.approx(30.4617, rel=1e-5)


def test_configuration_errors_carry_the_programs_message(tmp):
    bad = tmp / "bad.toml"
    bad.write_text('base = "tiny"\n[loop]\ngain = 7.0\n')
    with pytest.raises(fewha.ConfigError) as err:
        fewha.Config(str(bad))
    cli = run_cli("config", "--check", "--config", bad)
    assert cli.returncode == 2
    assert str(err.value) in cli.stderr
    with pytest.raises(fewha.ConfigError):
        fewha.Config.from_toml("[loop]\ngain = -1\n")
    with pytest.raises(fewha.ConfigError):
        fewha.Config("no-such-config")


OPERATORS = [  # name, keyword arguments of apply(), the same as command-line options
    ("dwt", {}, []), ("dwt", {"layer": 1}, ["--layer", "1"]),
    ("idwt", {}, []),
    ("propagate", {"wfs": 1}, ["--wfs", "1"]),
    ("propagate-adjoint", {"wfs": "NGS1"}, ["--wfs", "NGS1"]),
    ("sh", {"wfs": 0}, ["--wfs", "0"]), ("sh", {"wfs": 5}, ["--wfs", "5"]),
    ("sh-adjoint", {"wfs": 2}, ["--wfs", "2"]),
    ("noise-weight", {}, []),
    ("apply-M", {}, []), ("rhs", {}, []), ("solve", {}, []),
]


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
@pytest.mark.parametrize("name,kwargs,options", OPERATORS)
def test_operators_match_fewha_op(tiny, tmp, rng, name, kwargs, options, dtype):
    shape_in, shape_out = fewha.operator_shapes(name, tiny, **kwargs)
    x = rng.standard_normal(shape_in).astype(dtype)
    got = fewha.apply(name, tiny, x, **kwargs)
    assert got.dtype == dtype and got.shape == shape_out
    # The program on the same input, once through .npy and once through FITS files.
    for ext in ("npy", "fits"):
        src, dst = tmp / f"in.{ext}", tmp / f"out.{ext}"
        np.save(src, x) if ext == "npy" else write_fits(src, x)
        out = run_cli("op", name, "--config", "tiny", "--in", src, "--out", dst, *options,
                      "--threads", "1")
        assert out.returncode == 0, out.stderr
        back = np.load(dst) if ext == "npy" else read_fits(dst)
        assert back.dtype == dtype
        np.testing.assert_array_equal(got, back)


def test_solve_returns_the_nodal_layers_too(tiny, tmp, rng):
    s = rng.standard_normal(tiny.n_slopes)
    c, nodal = fewha.apply("solve", tiny, s, nodal=True, tol=1e-9, max_iters=5000)
    assert c.shape == nodal.shape == (tiny.n_coeffs,)
    b = fewha.apply("rhs", tiny, s)
    assert np.linalg.norm(fewha.apply("apply-M", tiny, c) - b) <= 1e-6 * np.linalg.norm(b)
    np.save(tmp / "s.npy", s)
    out = run_cli("op", "solve", "--config", "tiny", "--in", tmp / "s.npy", "--out",
                  tmp / "c.npy", "--nodal-out", tmp / "w.npy", "--tol", "1e-9", "--max-iters",
                  "5000")
    assert out.returncode == 0, out.stderr
    np.testing.assert_array_equal(c, np.load(tmp / "c.npy"))
    np.testing.assert_array_equal(nodal, np.load(tmp / "w.npy"))
    with pytest.raises(ValueError, match="nodal is only used by operator solve"):
        fewha.apply("rhs", tiny, s, nodal=True)


@pytest.mark.parametrize("layer", [0, 1])
def test_dwt_matches_pywavelets(tiny, rng, layer):
    n = tiny.layers[layer]["n"]
    f = rng.standard_normal((n, n))
    ours = fewha.apply("dwt", tiny, f, layer=layer)
    with warnings.catch_warnings():  # pywt warns for every level down to 1 x 1, as intended
        warnings.simplefilter("ignore", UserWarning)
        coeffs = pywt.wavedec2(f, "db3", mode="periodization",
                               level=tiny.layers[layer]["levels"])
    theirs = pywt.coeffs_to_array(coeffs)[0]
    np.testing.assert_allclose(ours, theirs, rtol=0, atol=1e-12)
    np.testing.assert_allclose(fewha.apply("idwt", tiny, ours, layer=layer), f, atol=1e-12)


def test_operator_input_errors(tiny):
    with pytest.raises(ValueError, match=r"expected input shape \(9, 9\)"):
        fewha.apply("sh", tiny, np.zeros(5, np.float32))
    with pytest.raises(TypeError, match="float32 or float64, got int64"):
        fewha.apply("dwt", tiny, np.zeros(tiny.n_coeffs, np.int64))
    with pytest.raises(ValueError, match="unknown operator 'nope'"):
        fewha.apply("nope", tiny, np.zeros(3))
    with pytest.raises(ValueError, match="layer is not used by operator sh"):
        fewha.apply("sh", tiny, np.zeros((9, 9)), layer=0)
    # A non-contiguous view is copied, not refused, for the operators.
    big = np.zeros((9, 18))
    assert fewha.apply("sh", tiny, big[:, ::2]).shape == (2 * tiny.n_active,)


def test_closed_loop_frames_match_fewha_reconstruct(tiny, tmp, rng):
    frames = (0.05 * rng.standard_normal((5, tiny.n_slopes))).astype(np.float32)
    rec = fewha.Reconstructor("tiny", loop="closed", iterations=3, threads=1)
    commands = np.stack([rec.step(s).copy() for s in frames])
    assert commands.dtype == np.float32 and commands.shape == (5, tiny.n_actuators)
    assert rec.last_report["iterations"] == 3
    np.save(tmp / "slopes.npy", frames)
    out = run_cli("reconstruct", "--config", "tiny", "--slopes", tmp / "slopes.npy", "--out",
                  tmp / "commands.npy", "--loop", "closed", "--iters", "3", "--threads", "1")
    assert out.returncode == 0, out.stderr
    np.testing.assert_array_equal(commands, np.load(tmp / "commands.npy"))
    # reset() starts again: the first frame's commands come back.
    rec.reset()
    np.testing.assert_array_equal(rec.step(frames[0]), commands[0])


def test_step_reads_float32_in_place_and_refuses_others(tiny):
    rec = fewha.Reconstructor("tiny", threads=1)
    s = np.zeros(tiny.n_slopes, np.float32)
    out = np.empty(tiny.n_actuators, np.float32)
    assert rec.step(s, out=out) is out  # written in place, no new array
    with pytest.raises(TypeError, match="slopes must be float32, got float64"):
        rec.step(np.zeros(tiny.n_slopes))
    with pytest.raises(ValueError, match="slopes must be C-contiguous"):
        rec.step(np.zeros(2 * tiny.n_slopes, np.float32)[::2])
    with pytest.raises(ValueError, match=r"slopes: expected shape \(%d,\)" % tiny.n_slopes):
        rec.step(np.zeros(3, np.float32))
    with pytest.raises(ValueError, match="out is read-only"):
        ro = np.empty(tiny.n_actuators, np.float32)
        ro.flags.writeable = False
        rec.step(s, out=ro)
    with pytest.raises(ValueError, match="not finite"):
        rec.step(np.full(tiny.n_slopes, np.nan, np.float32))


def test_two_threads_stepping_get_the_same_commands(tiny):
    # Two reconstructors stepping in two threads finish with the same commands as one after the
    # other (the frame runs without the GIL; each reconstructor is locked on its own).
    s = np.full(tiny.n_slopes, 0.01, np.float32)
    results = {}

    def run(key):
        rec = fewha.Reconstructor("tiny", threads=1)
        results[key] = [rec.step(s).copy() for _ in range(3)][-1]

    threads = [threading.Thread(target=run, args=(k,)) for k in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    np.testing.assert_array_equal(results[0], results[1])


def test_geometry_matches_fewha_geometry(tiny, tmp):
    g = tiny.geometry()
    assert g["lgs_subaperture_mask"].sum() == tiny.n_active
    assert g["slope_order"].shape == (tiny.n_slopes, 4)
    for fmt in ("npy", "fits"):
        out = run_cli("geometry", "--config", "tiny", "--out", tmp / fmt, "--format", fmt)
        assert out.returncode == 0, out.stderr
        for name, array in g.items():
            path = tmp / fmt / f"{name}.{fmt}"
            back = np.load(path) if fmt == "npy" else read_fits(path)
            np.testing.assert_array_equal(array, back)
