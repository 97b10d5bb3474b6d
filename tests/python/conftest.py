"""Shared fixtures of the Python module's tests (run by ctest: python_module)."""
import os
import pathlib
import subprocess

import numpy as np
import pytest

import fewha

CLI = os.environ.get("FEWHA_CLI", "fewha")


def run_cli(*args):
    """Runs the fewha program; returns its CompletedProcess (stdout, stderr as text)."""
    return subprocess.run([CLI, *map(str, args)], capture_output=True, text=True)


@pytest.fixture(scope="session")
def tiny():
    return fewha.System("tiny")


@pytest.fixture
def rng():
    return np.random.default_rng(20261218)


@pytest.fixture
def tmp(tmp_path):
    return pathlib.Path(tmp_path)


# A minimal FITS reader and writer of the tests' own (one primary image, no scaling), so that the
# program's cfitsio files are checked against an independent reading of the standard: axes listed
# fastest first (NAXIS1 = the last C axis), big-endian values, 2880-byte blocks.
def _card(key, value):
    return f"{key:<8}= {value:>20}".ljust(80)


def write_fits(path, a):
    a = np.ascontiguousarray(a)
    bitpix = {4: -32, 8: -64}[a.dtype.itemsize]
    cards = [_card("SIMPLE", "T"), _card("BITPIX", bitpix), _card("NAXIS", a.ndim)]
    cards += [_card(f"NAXIS{i + 1}", n) for i, n in enumerate(reversed(a.shape))]
    header = "".join(cards) + "END".ljust(80)
    header = header.ljust((len(header) + 2879) // 2880 * 2880)
    data = a.astype(a.dtype.newbyteorder(">")).tobytes()
    data += b"\0" * ((-len(data)) % 2880)
    pathlib.Path(path).write_bytes(header.encode("ascii") + data)


def read_fits(path):
    data = pathlib.Path(path).read_bytes()
    header, pos = {}, 0
    while True:
        card = data[pos:pos + 80].decode("ascii")
        pos += 80
        if card.startswith("END"):
            break
        if card[8:10] == "= ":
            header[card[:8].strip()] = card[10:].split("/")[0].strip()
    pos = (pos + 2879) // 2880 * 2880
    naxis = int(header["NAXIS"])
    shape = tuple(int(header[f"NAXIS{i}"]) for i in range(naxis, 0, -1))
    dtype = {"-32": ">f4", "-64": ">f8"}[header["BITPIX"]]
    count = int(np.prod(shape))
    itemsize = np.dtype(dtype).itemsize
    assert len(data) % 2880 == 0 and len(data) >= pos + itemsize * count
    values = np.frombuffer(data[pos:pos + itemsize * count], dtype=dtype).reshape(shape)
    return values.astype(values.dtype.newbyteorder("="))
