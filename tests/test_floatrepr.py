"""The CSV kernel (sains/native/floatrepr.c) writes every double as Python's ``repr`` writes it.

The authority is CPython's repr (David Gay's shortest round-trip digits and float_repr's layout); the
kernel computes its digits another way (Schubfach, with the 128-bit powers of ten of pow10_table.h),
so the comparison is between two independent derivations, over the doubles where they are most likely
to part: random bit patterns over the whole range, every power of two and its neighbours (where the
rounding interval is lopsided), powers of ten, integers about 2^53, subnormals, and each layout rule's
boundary.
"""

from __future__ import annotations

import ctypes
import math
import os
import shutil
import subprocess
import sys
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest

from orchestrator.stream import csv_bytes
from sains import native

NATIVE_DIR = Path(native.__file__).resolve().parent
sys.path.insert(0, str(NATIVE_DIR))
import pow10_table  # noqa: E402  (the header's generator, a script beside the C files)

sys.path.remove(str(NATIVE_DIR))

pytestmark = pytest.mark.skipif(native.CSV_ROWS is None, reason=f"no compiled kernels: {native.describe()}")


def _lines(kernel, values: np.ndarray) -> list[str]:
    """The kernel's lines for one column of ``values``."""
    a = np.ascontiguousarray(values, dtype=float)
    cap = len(a) * (native.REPR_MAX + 2)
    out = np.empty(cap, np.uint8)
    used = kernel(len(a), 1, a.ctypes.data, b",", b"\n", 1, out.ctypes.data, cap)
    assert used >= 0
    return out[:used].tobytes().decode().split("\n")[:-1]


def _doubles(seed: int, n_random: int) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    bits = rng.integers(0, 2 ** 63, n_random, dtype=np.int64).view(np.float64)
    bits = bits[np.isfinite(bits)]
    p2 = np.ldexp(1.0, np.arange(-1074, 1024))
    p10 = np.array([float(f"1e{k}") for k in range(-323, 309)])
    return {
        "random bit patterns, both signs": np.concatenate([bits, -bits[: n_random // 4]]),
        "normals scaled by 1e-30 to 1e30": rng.standard_normal(n_random // 2) * 10.0 ** rng.integers(-30, 31, n_random // 2),
        "powers of two and their neighbours": np.concatenate(
            [p2, np.nextafter(p2, np.inf), np.nextafter(p2, 0.0), np.nextafter(np.nextafter(p2, 0.0), 0.0)]),
        "powers of ten and their neighbours": np.concatenate([p10, np.nextafter(p10, np.inf), np.nextafter(p10, 0.0)]),
        "integers, about 2^53, and beyond": np.concatenate(
            [np.arange(0, 20000), 2.0 ** 53 - np.arange(500), 2.0 ** 53 + 2 * np.arange(500),
             rng.integers(0, 2 ** 62, 20000)]).astype(float),
        "subnormals": rng.integers(1, 2 ** 52, n_random // 10, dtype=np.int64).view(np.float64),
        "layout boundaries and specials": np.array(
            [0.0, -0.0, np.inf, -np.inf, np.nan, -np.nan, 5e-324, -5e-324, 2.2250738585072014e-308,
             2.225073858507201e-308, 1.7976931348623157e308, 1e-4, 1e-5, 9.999999999999999e-05, 0.00012345,
             1e16, 9999999999999998.0, 1.2345678901234568e16, 1e15, 123456789012345.6, 1e22, 1e23, 1e100,
             1e-100, 0.1, 0.2, 0.30000000000000004, 1 / 3, 2 / 3, 100.0, 1.5, -2.5e-7, 6.02214076e23]),
    }


def test_the_csv_kernel_writes_pythons_repr_of_every_kind_of_double():
    for name, values in _doubles(20261225, 400_000).items():
        want = [repr(x) for x in values.tolist()]
        got = _lines(native.CSV_ROWS, values)
        bad = [(float(w), w, g) for w, g in zip(want, got) if w != g]
        assert len(got) == len(want) and not bad, (name, len(bad), bad[:5])


def test_csv_bytes_gives_the_python_writers_bytes_with_and_without_the_kernel(monkeypatch):
    """A whole table, its header and the excel dialect's CRLF lines: the same bytes either way, and the
    bytes the csv module's own writer gives."""
    import csv
    import io

    rng = np.random.default_rng(7)
    cols = ["time_s", "error_north_m", "nees_pos", "flag"]
    table = {"time_s": np.arange(0.0, 50.0, 0.1), "error_north_m": rng.standard_normal(500) * 300.0,
             "nees_pos": rng.chisquare(3, 500), "flag": np.where(rng.random(500) < 0.1, np.nan, 1.0)}
    with_kernel = csv_bytes(table, cols, header=True)
    monkeypatch.setattr(native, "CSV_ROWS", None)
    assert csv_bytes(table, cols, header=True) == with_kernel
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(cols)
    w.writerows(zip(*(table[c].tolist() for c in cols)))
    assert buf.getvalue().encode() == with_kernel


def test_the_csv_kernel_refuses_a_buffer_too_short_for_the_longest_values():
    a = np.full((3, 2), -2.2250738585072014e-308)
    cap = 3 * (2 * (native.REPR_MAX + 1) + 2)
    out = np.empty(cap, np.uint8)
    assert native.CSV_ROWS(3, 2, a.ctypes.data, b",", b"\r\n", 2, out.ctypes.data, cap - 1) == -1
    used = native.CSV_ROWS(3, 2, a.ctypes.data, b",", b"\r\n", 2, out.ctypes.data, cap)
    assert out[:used].tobytes() == b"-2.2250738585072014e-308,-2.2250738585072014e-308\r\n" * 3


def test_the_powers_of_ten_are_their_generators_and_bound_ten_to_the_k_from_above():
    """pow10_table.h is the script's output, and each entry g is the 128-bit ceiling of 10^k 2^-r:
    (g - 1) 2^r < 10^k <= g 2^r with 2^127 <= g < 2^128, checked in exact rationals."""
    assert (NATIVE_DIR / "pow10_table.h").read_text() == pow10_table.text()
    for k in range(pow10_table.K_MIN, pow10_table.K_MAX + 1):
        g = pow10_table.entry(k)
        assert 1 << 127 <= g < 1 << 128, k
        ten_k = Fraction(10) ** k
        fl = math.floor(k * math.log2(10.0))  # floor(log2 10^k), made exact below
        while Fraction(2) ** fl > ten_k:
            fl -= 1
        while Fraction(2) ** (fl + 1) <= ten_k:
            fl += 1
        r = fl - 127
        assert (g - 1) * Fraction(2) ** r < ten_k <= g * Fraction(2) ** r, k


@pytest.mark.skipif(shutil.which(os.environ.get("CC", "cc")) is None, reason="no C compiler")
def test_the_multiply_without_128_bit_integers_gives_the_same_reprs(tmp_path):
    """A compiler without ``unsigned __int128`` takes floatrepr.c's 32-bit-halves multiply: built so here,
    it writes what repr writes."""
    lib = tmp_path / "floatrepr_portable.so"
    subprocess.run([os.environ.get("CC", "cc"), "-O2", "-shared", "-fPIC", "-U__SIZEOF_INT128__", "-o", str(lib),
                    str(NATIVE_DIR / "floatrepr.c")], check=True, capture_output=True)
    probe = tmp_path / "probe.c"
    probe.write_text("#if defined(__SIZEOF_INT128__)\n#error still defined\n#endif\n")
    subprocess.run([os.environ.get("CC", "cc"), "-U__SIZEOF_INT128__", "-fsyntax-only", str(probe)], check=True)
    fn = ctypes.CDLL(str(lib)).sains_csv_rows
    fn.restype, fn.argtypes = native._L, next(s[3] for s in native._SIGNATURES if s[0] == "CSV_ROWS")
    for name, values in _doubles(11, 100_000).items():
        want = [repr(x) for x in values.tolist()]
        assert _lines(fn, values) == want, name
