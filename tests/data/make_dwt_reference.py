#!/usr/bin/python3
"""Reference vectors for the 2-D periodic db3 DWT (kernels/dwt.hpp; docs/mathematics.md,
Wavelets W and the prior D).

Run from anywhere with the Debian python (it has pywt):
    /usr/bin/python3 tests/data/make_dwt_reference.py
Writes, next to this script, for n in 2, 4, 8, 16, 64, 128 (levels = log2 n):
    dwt_input_n<N>.npy   seeded standard-normal n x n field f[y][x], float64, C order
    dwt_coeffs_n<N>.npy  coeffs_to_array(wavedec2(f, 'db3', mode='periodization', level=log2 n))[0]

pywt warns "Level value of J is too high: all coefficients will experience boundary effects"
for every J above dwt_max_level(n, 6) (e.g. J >= 1 for n = 2), but it does not refuse: it
carries out the full decomposition with periodic wrap-around. This script checks that the
decomposition really reaches 1 x 1, that it equals an independent transcription of the
convention used in kernels/dwt.cpp, and that waverec2 inverts it.
"""
import pathlib
import warnings

import numpy as np
import pywt

HERE = pathlib.Path(__file__).resolve().parent
SIZES = (2, 4, 8, 16, 64, 128)
SEED = 20240611


def analysis_1d(x, h, g):
    """One periodic level along the last axis: a[i] = sum_k h[k] x[(2i + 3 - k) mod N]."""
    n = x.shape[-1]
    i = np.arange(n // 2)
    a = sum(h[k] * x[..., (2 * i + 3 - k) % n] for k in range(6))
    d = sum(g[k] * x[..., (2 * i + 3 - k) % n] for k in range(6))
    return np.concatenate([a, d], axis=-1)


def mallat_dwt2(f):
    """Full decomposition in the Mallat layout, written from the convention, not from pywt."""
    h = np.array(pywt.Wavelet("db3").dec_lo)
    g = np.array([(-1) ** (k + 1) * h[5 - k] for k in range(6)])
    assert np.array_equal(g, np.array(pywt.Wavelet("db3").dec_hi))
    c = f.copy()
    m = f.shape[0]
    while m >= 2:
        block = analysis_1d(c[:m, :m], h, g)            # along x: [lo | hi] per row
        c[:m, :m] = analysis_1d(block.T, h, g).T        # along y: [lo ; hi] per column
        m //= 2
    return c


def main():
    rng = np.random.default_rng(SEED)
    for n in SIZES:
        levels = int(np.log2(n))
        f = rng.standard_normal((n, n))
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            coeffs = pywt.wavedec2(f, "db3", mode="periodization", level=levels)
        for w in caught:
            assert "too high" in str(w.message), w.message
        assert coeffs[0].shape == (1, 1), "pywt did not decompose down to 1 x 1"
        assert len(coeffs) == levels + 1
        arr, _ = pywt.coeffs_to_array(coeffs)
        assert arr.shape == (n, n)
        mine = mallat_dwt2(f)
        err = np.abs(mine - arr).max()
        assert err < 1e-13, f"n={n}: convention transcription differs from pywt by {err}"
        back = pywt.waverec2(coeffs, "db3", mode="periodization")
        assert np.abs(back - f).max() < 1e-12
        np.save(HERE / f"dwt_input_n{n}.npy", np.ascontiguousarray(f, dtype=np.float64))
        np.save(HERE / f"dwt_coeffs_n{n}.npy", np.ascontiguousarray(arr, dtype=np.float64))
        print(f"n={n:4d} levels={levels}: max |convention - pywt| = {err:.2e}, "
              f"{len(caught)} 'level too high' warnings")
    print(f"pywt {pywt.__version__}, numpy {np.__version__}, seed {SEED}")


if __name__ == "__main__":
    main()
