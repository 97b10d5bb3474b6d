"""Writes the seed corpora of the fuzz targets (fuzz/corpus/config, fuzz/corpus/npy).

Run with /usr/bin/python3 (numpy) from any directory; re-running rewrites the same files. The
shipped configurations and the tests/data/npy_*.npy fixtures are copied; the rest are edge
cases the readers must accept or refuse cleanly (docs/reliability.md, "Fuzzing").
"""
import glob
import io
import os
import shutil

import numpy as np

here = os.path.dirname(os.path.abspath(__file__))
root = os.path.dirname(os.path.dirname(here))


def write(sub, name, data):
    mode = "wb" if isinstance(data, bytes) else "w"
    with open(os.path.join(here, sub, name), mode) as f:
        f.write(data)


# --- configurations -------------------------------------------------------------------------
for path in sorted(glob.glob(os.path.join(root, "configs", "*.toml"))):
    shutil.copy(path, os.path.join(here, "config", "shipped_" + os.path.basename(path)))

write("config", "empty.toml", "")
write("config", "base_tiny_override.toml",
      'base = "elt-half"\nname = "low flux"\n[lgs]\nphotons = 500\n[ngs]\nphotons = 50.5\n'
      '[loop]\nmode = "open"\niterations = 4\ndelay_frames = 1\n')
write("config", "base_unknown.toml", 'base = "maori"\n')
write("config", "base_wrong_type.toml", "base = 3\n")
write("config", "arrays_of_tables.toml",
      'base = "tiny"\n[[layers]]\naltitude = 0.0\ncn2_fraction = 1.0\nlevels = 4\n'
      'spacing = 0.5\n[[dms]]\naltitude = 0.0\nactuators = 9\npitch = 0.5\n')
write("config", "inline_tables.toml",
      'base = "tiny"\nlayers = [{altitude = 0, cn2_fraction = 0.5, levels = 4, spacing = 0.5},'
      ' {altitude = 4e3, cn2_fraction = 0.5, levels = 3, spacing = 1}]\n'
      'telescope = {diameter = 4, n_sub = 8}\n')
write("config", "non_finite.toml", "[telescope]\ndiameter = nan\n[lgs]\nphotons = -inf\n")
write("config", "integer_limits.toml",
      "[telescope]\nn_sub = 9223372036854775807\n[atmosphere]\nseed = -1\n"
      "[loop]\niterations = 0x7fffffff\n")
write("config", "wrong_types.toml",
      '[telescope]\ndiameter = "37"\n[lgs]\nazimuths_deg = [0, "a"]\n'
      "[reconstructor]\ntip_tilt_removal = 1\n[loop]\nrate_hz = 1979-05-27T07:32:00Z\n")
write("config", "unknown_keys.toml", "[telescope]\ncolour = 'blue'\n[[dms]]\nx = 1\n")
write("config", "unicode_name.toml",
      'name = "s\\u00e9eing \\U0001F52D \\t tab"\n[science]\noffsets_arcsec = [0, 1e1, 2.5e+1]\n')
write("config", "syntax_error.toml", "[telescope\ndiameter = = 3\n")
write("config", "duplicate_key.toml", "[lgs]\ncount = 4\ncount = 5\n")
write("config", "big_levels.toml",
      'base = "tiny"\n[[layers]]\naltitude = 0.0\ncn2_fraction = 1.0\nlevels = 12\n'
      "spacing = 1e-300\n[[dms]]\naltitude = 0.0\nactuators = 2147483647\npitch = 1e308\n")
write("config", "multiline_strings.toml",
      'name = """multi\nline"""\n[loop]\nmode = \'\'\'closed\'\'\'\n')

# --- npy files ------------------------------------------------------------------------------
for path in sorted(glob.glob(os.path.join(root, "tests", "data", "npy_*.npy"))):
    shutil.copy(path, os.path.join(here, "npy", os.path.basename(path)))


def saved(array, version=None):
    buffer = io.BytesIO()
    np.lib.format.write_array(buffer, array, version=version)
    return buffer.getvalue()


write("npy", "f64_empty_1d.npy", saved(np.zeros(0)))
write("npy", "f32_empty_2d.npy", saved(np.zeros((0, 5), dtype=np.float32)))
write("npy", "f64_v3.npy", saved(np.arange(4.0), version=(3, 0)))
write("npy", "f32_3d.npy", saved(np.arange(24, dtype=np.float32).reshape(2, 3, 4)))
def with_header(dict_text, payload, major=1):
    """An npy file with the given header dict text, padded as NEP 1 says (to 64 bytes)."""
    length_bytes = 2 if major == 1 else 4
    text = dict_text.encode("latin1")
    pad = (-(6 + 2 + length_bytes + len(text) + 1)) % 64
    text += b" " * pad + b"\n"
    return (b"\x93NUMPY" + bytes([major, 0]) + len(text).to_bytes(length_bytes, "little") +
            text + payload)


values3 = np.arange(3.0).tobytes()
write("npy", "f64_native_order.npy",
      with_header("{'descr': '=f8', 'fortran_order': False, 'shape': (3,), }", values3))
write("npy", "f64_python2_shape.npy",
      with_header("{'descr': '<f8', 'fortran_order': False, 'shape': (3L,), }", values3))
write("npy", "f64_keys_reordered.npy",
      with_header('{"shape": (3,), "fortran_order": False, "descr": "<f8"}', values3))
write("npy", "f64_huge_empty_shape.npy",
      with_header("{'descr': '<f8', 'fortran_order': False, "
                  "'shape': (0, 18446744073709551615, 99), }", b""))
write("npy", "f64_overflowing_shape.npy",
      with_header("{'descr': '<f8', 'fortran_order': False, "
                  "'shape': (4294967296, 4294967296, 2), }", values3))
write("npy", "f32_fortran_1d.npy",
      with_header("{'descr': '<f4', 'fortran_order': True, 'shape': (2,), }",
                  np.arange(2, dtype=np.float32).tobytes()))
write("npy", "structured.npy", saved(np.zeros(2, dtype=[("x", "<f8"), ("y", "<f4")])))
write("npy", "complex.npy", saved(np.zeros(2, dtype=np.complex128)))
write("npy", "npz_like.npy", b"PK\x03\x04" + bytes(40))
