"""The fewha program's FITS and big-endian .npy files, --slope-units and `fewha geometry`."""
import json

import numpy as np

import fewha
from conftest import read_fits, run_cli, write_fits


def test_reconstruct_slope_units_arcsec_is_the_rad_run(tiny, tmp, rng):
    arcsec = (0.002 * rng.standard_normal((3, tiny.n_slopes))).astype(np.float64)
    factor = fewha.Config("tiny").slope_rad_per_arcsec
    np.save(tmp / "arcsec.npy", arcsec)
    np.save(tmp / "rad.npy", arcsec * factor)
    common = ["--config", "tiny", "--threads", "1", "--loop", "open"]
    a = run_cli("reconstruct", "--slopes", tmp / "arcsec.npy", "--slope-units", "arcsec",
                "--out", tmp / "a.npy", *common)
    b = run_cli("reconstruct", "--slopes", tmp / "rad.npy", "--out", tmp / "b.npy", *common)
    assert a.returncode == 0 and b.returncode == 0, a.stderr + b.stderr
    np.testing.assert_allclose(np.load(tmp / "a.npy"), np.load(tmp / "b.npy"), rtol=1e-5,
                               atol=1e-6 * np.abs(np.load(tmp / "b.npy")).max())
    assert np.abs(np.load(tmp / "b.npy")).max() > 0
    bad = run_cli("reconstruct", "--slopes", tmp / "rad.npy", "--slope-units", "mas", "--out",
                  tmp / "c.npy", *common)
    assert bad.returncode != 0 and "--slope-units" in bad.stderr


def test_reconstruct_reads_and_writes_fits(tiny, tmp, rng):
    s = (0.05 * rng.standard_normal((2, tiny.n_slopes))).astype(np.float32)
    write_fits(tmp / "s.fits", s)
    np.save(tmp / "s.npy", s)
    common = ["--config", "tiny", "--threads", "1"]
    f = run_cli("reconstruct", "--slopes", tmp / "s.fits", "--out", tmp / "a.fits", *common)
    n = run_cli("reconstruct", "--slopes", tmp / "s.npy", "--out", tmp / "a.npy", *common)
    assert f.returncode == 0 and n.returncode == 0, f.stderr + n.stderr
    np.testing.assert_array_equal(read_fits(tmp / "a.fits"), np.load(tmp / "a.npy"))


def test_fits_and_big_endian_errors_and_swaps(tiny, tmp):
    # A big-endian .npy (np.save of astropy data) is read by swapping, with the same result.
    x = np.linspace(-1, 1, tiny.n_coeffs)
    np.save(tmp / "le.npy", x)
    np.save(tmp / "be.npy", x.astype(">f8"))
    for name in ("le", "be"):
        out = run_cli("op", "dwt", "--config", "tiny", "--in", tmp / f"{name}.npy", "--out",
                      tmp / f"{name}_out.npy")
        assert out.returncode == 0, out.stderr
    np.testing.assert_array_equal(np.load(tmp / "le_out.npy"), np.load(tmp / "be_out.npy"))
    # Wrong shape and integer FITS are refused with the file named; nothing is written.
    write_fits(tmp / "short.fits", np.zeros(5))
    out = run_cli("op", "dwt", "--config", "tiny", "--in", tmp / "short.fits", "--out",
                  tmp / "o.fits")
    assert out.returncode == 1
    assert f"--in {tmp / 'short.fits'}: expected shape ({tiny.n_coeffs},)" in out.stderr
    (tmp / "int.fits").write_bytes((tmp / "short.fits").read_bytes().replace(
        b"BITPIX  =                  -64", b"BITPIX  =                   16"))
    out = run_cli("op", "dwt", "--config", "tiny", "--in", tmp / "int.fits", "--out",
                  tmp / "o.fits")
    assert out.returncode == 1 and "BITPIX 16 (int16) is not supported" in out.stderr
    assert not (tmp / "o.fits").exists()


def test_geometry_json_describes_every_file(tiny, tmp):
    out = run_cli("geometry", "--config", "tiny", "--out", tmp / "g")
    assert out.returncode == 0, out.stderr
    desc = json.loads((tmp / "g" / "geometry.json").read_text())
    assert desc["config"] == "tiny"
    assert desc["sizes"]["n_slopes"] == tiny.n_slopes
    assert len(desc["wfs"]) == len(tiny.wfs) and desc["wfs"][-1]["height"] is None
    for name, entry in desc["files"].items():
        assert list(np.load(tmp / "g" / name).shape) == entry["shape"], name
    order = np.load(tmp / "g" / "slope_order.npy")
    centres = np.load(tmp / "g" / "lgs_subaperture_centres.npy")
    n_active = tiny.n_active
    # LGS1's slopes: x of every active subaperture, then y, in the order of the centres.
    assert (order[:n_active, 1] == 0).all() and (order[n_active:2 * n_active, 1] == 1).all()
    d = tiny.subaperture_size
    np.testing.assert_allclose(centres[:, 0], (order[:n_active, 3] + 0.5 - tiny.n_sub / 2) * d)
    # The NGS slopes are on the big grid; its mask has as many active entries as NGS1 has / 2.
    ngs = desc["wfs"][-1]
    assert np.load(tmp / "g" / "ngs_subaperture_mask.npy").sum() == ngs["n_slopes"] // 2
    assert desc["units"]["slope_rad_per_arcsec"] == fewha.Config("tiny").slope_rad_per_arcsec
    bad = run_cli("geometry", "--config", "tiny", "--out", tmp / "g", "--format", "csv")
    assert bad.returncode != 0
