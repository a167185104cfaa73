"""The on-disk cache of parsed gravity files: keyed by content, exact, and never trusted when damaged."""

from __future__ import annotations

import shutil

import numpy as np
import pytest

from sains import gravity as G


@pytest.fixture()
def field_copy(tmp_path, monkeypatch):
    monkeypatch.setenv("SAINS_CACHE_DIR", str(tmp_path / "cache"))
    src = G._DATA_DIR / G.FIELD_KEYS["grgm1200l"]["file"]
    dst = tmp_path / src.name
    shutil.copy(src, dst)
    return dst


def _parse(path):
    st = path.stat()
    return G._parse_file_cached.__wrapped__(str(path), st.st_size, st.st_mtime_ns)  # bypass the in-process cache


def _reference(path):
    return G._parse_shadr(path.read_text(), path.name)


def test_cached_parse_is_the_parse_to_the_bit(field_copy):
    first = _parse(field_copy)
    files = list((field_copy.parent / "cache").glob("field-*.npz"))
    assert len(files) == 1
    second = _parse(field_copy)  # from the cache
    ref = _reference(field_copy)
    for parsed in (first, second):
        assert np.array_equal(parsed["C"], ref["C"]) and np.array_equal(parsed["S"], ref["S"])
        assert all(parsed[k] == ref[k] for k in G._FIELD_SCALARS)


def test_changed_content_same_size_and_time_is_parsed_again(field_copy):
    import os

    before = _parse(field_copy)
    st = field_copy.stat()
    text = field_copy.read_text()
    c20 = "-9.0878251047406001E-05"  # C20 of the file, changed in its 12th digit: same size
    assert text.count(c20) == 1
    field_copy.write_text(text.replace(c20, "-9.0878251047416001E-05"))
    os.utime(field_copy, ns=(st.st_atime_ns, st.st_mtime_ns))
    assert field_copy.stat().st_size == st.st_size
    after = _parse(field_copy)
    assert after["sha256"] != before["sha256"]
    assert np.array_equal(after["C"], _reference(field_copy)["C"])
    assert after["C"][2, 0] != before["C"][2, 0]


def test_damaged_cache_is_ignored(field_copy):
    _parse(field_copy)
    (cache,) = (field_copy.parent / "cache").glob("field-*.npz")
    cache.write_bytes(b"not a zip")
    again = _parse(field_copy)
    assert np.array_equal(again["C"], _reference(field_copy)["C"])
