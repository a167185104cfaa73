"""A serialization of block states and checkpoints that cannot run code (no pickle).

A state is a tree of dicts (string keys), lists, tuples, None, bools, ints (any size), floats, strings,
bytes, numpy scalars and numpy arrays (no object dtype), as :meth:`sains.block.Block.get_state`
returns: random generators as their ``bit_generator.state`` dicts, whose 128-bit integers are kept
exactly.  The bytes are::

    b"SAINS-STATE\\n"                       magic (12 bytes)
    {"format": "sains-state", "version": 1, "tree_bytes": N, "npz_bytes": M, "sha256": "<hex>"}\\n
    <N bytes>  the tree as UTF-8 JSON; every value tagged: {"d": [[key, v], ...]}, {"l": [...]},
               {"t": [...]}, {"i": "<decimal>"}, {"f": "<float.hex>"}, {"b": "<base64>"},
               {"a": "<npz member>"} for an array or numpy scalar; JSON null/true/false/strings as is
    <M bytes>  the arrays, one NumPy .npz (read with allow_pickle=False)

``sha256`` is the SHA-256 of the tree and npz bytes.  :func:`loads` checks the magic, the format
version, the lengths and the checksum before it parses anything, and raises :class:`StateFormatError`
(a ValueError) with one sentence on what is wrong: a pickle (the format of earlier sains versions,
never loaded since it can run code), an empty, truncated or corrupted file, or another version.
"""

from __future__ import annotations

import base64
import hashlib
import io
import json

import numpy as np

__all__ = ["dumps", "loads", "StateFormatError", "MAGIC", "VERSION", "is_pickle"]

MAGIC = b"SAINS-STATE\n"
VERSION = 1
_MAX_HEADER = 4096


class StateFormatError(ValueError):
    """Bytes that are not a readable sains state (the message says why, in one sentence)."""


def is_pickle(data: bytes) -> bool:
    """Pickle protocol 2+ starts with PROTO (0x80) and the protocol number."""
    return len(data) >= 2 and data[0] == 0x80 and 2 <= data[1] <= 5


def _enc(v, arrays: dict, path: str):
    t = type(v)
    if v is None or t is bool or t is str:
        return v
    if t is int:
        return {"i": str(v)}
    if t is float:
        return {"f": v.hex()}
    if t is dict:
        out = []
        for k, x in v.items():
            if type(k) is not str:
                raise TypeError(f"state {path}: key {k!r} is not a string")
            out.append([k, _enc(x, arrays, f"{path}.{k}")])
        return {"d": out}
    if t is list or t is tuple:
        return {"l" if t is list else "t": [_enc(x, arrays, f"{path}[{j}]") for j, x in enumerate(v)]}
    if t is bytes:
        return {"b": base64.b64encode(v).decode()}
    if isinstance(v, (np.ndarray, np.generic)):
        a = np.asarray(v)
        if a.dtype.hasobject:
            raise TypeError(f"state {path}: an object array cannot be stored")
        key = f"a{len(arrays)}"
        arrays[key] = (a, isinstance(v, np.generic))
        return {"a": key}
    raise TypeError(f"state {path}: a {t.__name__} cannot be stored (only dicts, lists, tuples, numbers, "
                    "strings, bytes and numpy arrays)")


def dumps(state) -> bytes:
    """The bytes of ``state`` (TypeError naming the first value that cannot be stored)."""
    arrays: dict = {}
    tree = json.dumps(_enc(state, arrays, "state"), separators=(",", ":")).encode()
    buf = io.BytesIO()
    np.savez(buf, **{k: a for k, (a, _) in arrays.items()},
             **{f"{k}_scalar": np.array(s) for k, (_, s) in arrays.items()})
    npz = buf.getvalue()
    header = {"format": "sains-state", "version": VERSION, "tree_bytes": len(tree), "npz_bytes": len(npz),
              "sha256": hashlib.sha256(tree + npz).hexdigest()}
    return MAGIC + json.dumps(header).encode() + b"\n" + tree + npz


def _dec(v, arrays):
    if v is None or isinstance(v, (bool, str)):
        return v
    (tag, x), = v.items()
    if tag == "i":
        return int(x)
    if tag == "f":
        return float.fromhex(x)
    if tag == "d":
        return {k: _dec(y, arrays) for k, y in x}
    if tag == "l":
        return [_dec(y, arrays) for y in x]
    if tag == "t":
        return tuple(_dec(y, arrays) for y in x)
    if tag == "b":
        return base64.b64decode(x)
    if tag == "a":
        a = arrays[x]
        return a[()] if bool(arrays[f"{x}_scalar"]) else a
    raise StateFormatError(f"unknown tag {tag!r}")


def loads(data: bytes):
    """The state in ``data`` (StateFormatError, one sentence, if it is not a readable sains state)."""
    data = bytes(data)
    if not data:
        raise StateFormatError("is empty")
    if is_pickle(data):
        raise StateFormatError("is a pickle (the format of sains before state format 1), which is never loaded "
                               "since loading it can run code")
    if not data.startswith(MAGIC):
        raise StateFormatError("is not a sains state (no SAINS-STATE header)")
    end = data.find(b"\n", len(MAGIC), len(MAGIC) + _MAX_HEADER)
    try:
        header = json.loads(data[len(MAGIC):end]) if end > 0 else None
        n, m, digest = int(header["tree_bytes"]), int(header["npz_bytes"]), str(header["sha256"])
        version = header["version"]
    except (ValueError, TypeError, KeyError):
        raise StateFormatError("has a damaged header (truncated or corrupted)") from None
    if header.get("format") != "sains-state" or version != VERSION:
        raise StateFormatError(f"is state format version {version!r}; this sains reads version {VERSION}")
    body = data[end + 1:]
    if len(body) != n + m:
        raise StateFormatError(f"is {'truncated' if len(body) < n + m else 'longer than its header says'} "
                               f"({len(body)} of {n + m} bytes after the header)")
    if hashlib.sha256(body).hexdigest() != digest:
        raise StateFormatError("fails its SHA-256 checksum (corrupted)")
    try:
        with np.load(io.BytesIO(body[n:]), allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
        return _dec(json.loads(body[:n]), arrays)
    except (ValueError, KeyError, TypeError, AttributeError, OSError, RecursionError) as exc:  # crafted content
        raise StateFormatError(f"cannot be decoded ({type(exc).__name__}: {exc})") from None
