"""Writes the seed corpus of fuzz_fits (fuzz/corpus/fits): FITS images written by hand after the
standard (no astropy), accepted ones and ones read_fits must refuse cleanly.

Run with /usr/bin/python3 (numpy) from any directory; re-running rewrites the same files.
"""
import os

import numpy as np

here = os.path.join(os.path.dirname(os.path.abspath(__file__)), "fits")


def card(key, value):
    return f"{key:<8}= {value:>20}".ljust(80)


def hdu(a, first=True, extra=(), bitpix=None):
    a = np.asarray(a)
    bitpix = bitpix or {np.dtype("float32"): -32, np.dtype("float64"): -64}.get(a.dtype, 16)
    cards = [card("SIMPLE", "T") if first else card("XTENSION", "'IMAGE   '"),
             card("BITPIX", bitpix), card("NAXIS", a.ndim)]
    cards += [card(f"NAXIS{i + 1}", n) for i, n in enumerate(reversed(a.shape))]
    if not first:
        cards += [card("PCOUNT", 0), card("GCOUNT", 1)]
    cards += list(extra)
    header = "".join(cards) + "END".ljust(80)
    header = header.ljust((len(header) + 2879) // 2880 * 2880).encode("ascii")
    data = a.astype(a.dtype.newbyteorder(">")).tobytes() if a.ndim else b""
    return header + data + b"\0" * ((-len(data)) % 2880)


def write(name, data):
    with open(os.path.join(here, name), "wb") as f:
        f.write(data)


rng = np.random.default_rng(7)
write("f32_2d.fits", hdu(rng.standard_normal((3, 5)).astype(np.float32)))
write("f64_1d.fits", hdu(np.arange(7, dtype=np.float64)))
write("f64_3d.fits", hdu(rng.standard_normal((2, 3, 4))))
write("f64_nan.fits", hdu(np.array([1.0, np.nan, np.inf])))
write("empty_primary_then_image.fits", hdu(np.zeros(())) + hdu(np.ones((2, 2)), first=False))
write("int16_refused.fits", hdu(np.arange(4, dtype=">i2"), bitpix=16))
write("bscale_refused.fits", hdu(np.ones(3), extra=[card("BSCALE", "2.0")]))
write("truncated.fits", hdu(np.ones((40, 40)))[:2880 + 100])
write("header_only.fits", hdu(np.zeros(())))
write("not_fits.fits", b"SIMPLE = maybe\n" * 10)
