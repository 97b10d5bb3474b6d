"""Writes the small .npy fixtures that tests/test_npy.cpp reads (run from any directory)."""
import os

import numpy as np

here = os.path.dirname(os.path.abspath(__file__))


def path(name):
    return os.path.join(here, name)


# Readable files; the values are exact in binary so the test can compare with ==.
np.save(path("npy_f32_2d.npy"), (np.arange(12, dtype=np.float32).reshape(3, 4) / 8 - 0.25))
np.save(path("npy_f64_1d.npy"), np.linspace(-1.0, 1.0, 9))
np.save(path("npy_f64_nonfinite.npy"), np.array([1.0, -2.0, np.nan, np.inf]))
np.save(path("npy_f64_scalar.npy"), np.float64(2.5))
# 20 dimensions make numpy write a 182-byte header (xtensor 0.24.3's reader fails on it).
np.save(path("npy_f32_20d.npy"), np.array([3.0, -4.0], dtype=np.float32).reshape((1,) * 19 + (2,)))
with open(path("npy_f64_v2.npy"), "wb") as f:
    np.lib.format.write_array(f, np.array([[1.0, 2.0], [3.0, 4.0]]), version=(2, 0))

# Files read_npy must refuse.
np.save(path("npy_int64.npy"), np.arange(6, dtype=np.int64))
np.save(path("npy_fortran.npy"), np.asfortranarray(np.arange(6.0).reshape(2, 3)))
np.save(path("npy_big_endian.npy"), np.arange(3, dtype=">f8"))
np.save(path("npy_object.npy"), np.array([1, "a"], dtype=object), allow_pickle=True)
np.save(path("npy_f64_1000.tmp.npy"), np.arange(1000.0))
with open(path("npy_f64_1000.tmp.npy"), "rb") as f:
    whole = f.read()
os.remove(path("npy_f64_1000.tmp.npy"))
with open(path("npy_truncated.npy"), "wb") as f:
    f.write(whole[: 128 + 12 * 8])  # 128-byte preamble and header, then 12 of the 1000 values
with open(path("npy_truncated_header.npy"), "wb") as f:
    f.write(whole[:40])
with open(path("npy_not_npy.npy"), "w") as f:
    f.write("0.5 1.5 2.5\n")
