"""The installed versions of distributions, for the records of a run and the FMU build hash.

``importlib.metadata.version`` searches the whole of ``sys.path`` for every name it is
asked (measured: 40 ms for the eleven packages a run records, a twentieth of the start-up
of a one-second run).  :func:`versions` lists each ``sys.path`` directory once, takes the
first ``<name>-<version>.dist-info`` of each name in path order (the order
``importlib.metadata`` searches in), and reads the ``Version`` field of its ``METADATA``,
which is what ``importlib.metadata.version`` returns.  A name it does not find that way
(an ``.egg-info``, a zip on the path) is asked of ``importlib.metadata`` as before.
"""

from __future__ import annotations

import os
import re
import sys

__all__ = ["versions"]

_SEP = re.compile(r"[-_.]+")


def _normal(name: str) -> str:
    """A distribution name normalised as in the packaging specifications (PEP 503)."""
    return _SEP.sub("-", name).lower()


def _metadata_version(dist_info: str) -> str | None:
    try:
        with open(os.path.join(dist_info, "METADATA"), encoding="utf-8", errors="replace") as f:
            for line in f:
                if not line.strip():
                    return None  # the end of the headers
                if line.startswith("Version:"):
                    return line[len("Version:"):].strip()
    except OSError:
        return None
    return None


def versions(names) -> dict[str, str]:
    """``{name: version}`` of those of ``names`` that are installed, as ``importlib.metadata.version``."""
    want = {_normal(n): n for n in names}
    found: dict[str, str] = {}
    for entry in sys.path:
        if len(found) == len(want):
            break
        try:
            listing = os.listdir(entry or ".")
        except OSError:
            continue
        for item in listing:
            if not item.endswith(".dist-info"):
                continue
            key = _normal(item[:-len(".dist-info")].partition("-")[0])
            if key in want and want[key] not in found:
                v = _metadata_version(os.path.join(entry or ".", item))
                if v is not None:
                    found[want[key]] = v
    missing = [n for n in names if n not in found]
    if missing:
        import importlib.metadata as md

        for n in missing:
            try:
                found[n] = md.version(n)
            except md.PackageNotFoundError:
                pass
    return {n: found[n] for n in names if n in found}
