"""Shared test fixtures: the authorities' kernels straight from ../shared/data."""

from __future__ import annotations

from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SHARED_DATA = REPO.parent / "shared" / "data"


def shared_or_packaged(name: str) -> Path:
    """A reference file from ../shared/data, else the copy shipped in sains/data."""
    p = SHARED_DATA / name
    return p if p.exists() else REPO / "sains" / "data" / name


@pytest.fixture(scope="session")
def spice():
    """spiceypy with a clean kernel pool; tests load what they need."""
    spiceypy = pytest.importorskip("spiceypy")
    spiceypy.kclear()
    yield spiceypy
    spiceypy.kclear()
