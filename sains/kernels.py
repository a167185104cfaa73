"""Reader for NAIF text kernels (PCK ``.tpc``, leap seconds ``.tls``).

The format is documented in NAIF's "Kernel Required Reading": only the text
between a ``\\begindata`` line and the next ``\\begintext`` line is data; in
it, ``NAME = value`` assigns and ``NAME += value`` appends; a value is a
number (``D`` or ``E`` exponents), a quoted string, an ``@`` date, or a
parenthesised list of them spread over any number of lines.  A later
assignment to the same name replaces the earlier one.
"""

from __future__ import annotations

import re
from functools import lru_cache
from pathlib import Path

from .errors import SainsInputError

__all__ = ["read_text_kernel", "data_path", "resolve_kernel", "cache_dir", "write_cache_file"]

_DATA_DIR = Path(__file__).resolve().parent / "data"

#: a number of the format: D or E exponents (converted by :data:`_EXPONENT`)
_NUMBER = r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[EeDd][+-]?\d+)?"
_EXPONENT = str.maketrans("Dd", "Ee")
_TOKEN = re.compile(
    r"""\s*(?:
        (?P<lparen>\() |
        (?P<rparen>\)) |
        (?P<comma>,) |
        (?P<str>'(?:[^']|'')*') |
        (?P<date>@[^\s,()]+) |
        (?P<num>""" + _NUMBER + r""")
    )""",
    re.VERBOSE,
)
_ASSIGN = re.compile(r"\s*([A-Za-z0-9_./\-]+)\s*(\+?=)\s*")


def data_path(name: str) -> Path:
    """Path of a data file shipped in ``sains/data``."""
    return _DATA_DIR / name


def cache_dir() -> Path:
    """Where what is derived from the data files is kept (the catalogue, the parsed gravity fields and
    kernels): ``$SAINS_CACHE_DIR``, else ``~/.cache/sains``."""
    import os

    env = os.environ.get("SAINS_CACHE_DIR")
    return Path(env) if env else Path.home() / ".cache" / "sains"


def write_cache_file(file: Path, write) -> OSError | None:
    """Write a cache file atomically: ``write(fh)`` into a new temporary file beside it (binary), renamed
    over it.  A cache that cannot be written only costs the next start its derivation again: the error is
    returned (None when written), for a caller that reports it."""
    import os
    import tempfile

    try:
        file.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=file.parent, prefix=file.name + ".", suffix=".tmp")
        try:
            with os.fdopen(fd, "wb") as fh:
                write(fh)
            os.replace(tmp, file)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
    except OSError as exc:
        return exc
    return None


def resolve_kernel(name_or_path: str | Path) -> Path:
    """A kernel given by a file name shipped with sains or by a path."""
    p = Path(name_or_path)
    if not p.is_absolute() and not p.exists() and data_path(str(name_or_path)).exists():
        return data_path(str(name_or_path))
    return p


def _data_sections(text: str) -> list[tuple[int, str]]:
    """(first line number, text) of each ``\\begindata`` section."""
    sections: list[tuple[int, str]] = []
    in_data = False
    buf: list[str] = []
    start = 0
    for n, line in enumerate(text.splitlines(), start=1):
        marker = line.strip()
        if marker == "\\begindata":
            if in_data and buf:
                sections.append((start, "\n".join(buf)))
            in_data, buf, start = True, [], n + 1
            continue
        if marker == "\\begintext":
            if in_data and buf:
                sections.append((start, "\n".join(buf)))
            in_data, buf = False, []
            continue
        if in_data:
            buf.append(line)
    if in_data and buf:
        sections.append((start, "\n".join(buf)))
    return sections


#: a list's text when it holds only numbers (and commas, which separate nothing more than spaces do)
_NUMBERS = re.compile(r"(?:[\s,]+|" + _NUMBER + r")*")
_SPACE = re.compile(r"\s*")


def _number_list(text: str, start: int) -> tuple[list[float], int] | None:
    """The values of a list of numbers only, whose text begins at ``start`` (after its '('), and the
    position after its ')', taken at once: what the token by token reading gives (each piece between
    spaces and commas a number of the grammar, converted as :func:`_parse_value` converts it). None when
    the list holds anything else, or two numbers without a space between them: read token by token."""
    close = text.find(")", start)
    if close < 0:
        return None
    body = text[start:close]
    if not _NUMBERS.fullmatch(body):
        return None
    try:
        return [float(x) for x in body.replace(",", " ").translate(_EXPONENT).split()], close + 1
    except ValueError:  # numbers written together ("1.0-2.0"): the tokens tell them apart
        return None


def _parse_value(tok) -> float | str:
    if tok.group("num") is not None:
        return float(tok.group("num").translate(_EXPONENT))
    if tok.group("str") is not None:
        return tok.group("str")[1:-1].replace("''", "'")
    return tok.group("date")


def _parse_section(path: Path, first_line: int, text: str, out: dict) -> None:
    pos = 0
    n = len(text)

    def where(p: int) -> str:
        return f"{path.name} line {first_line + text.count(chr(10), 0, p)}"

    while True:
        pos = _SPACE.match(text, pos).end()
        if pos >= n:
            return
        m = _ASSIGN.match(text, pos)
        if not m:
            snippet = text[pos:pos + 30].split("\n")[0]
            raise SainsInputError("kernel file", str(path),
                                  f"malformed at {where(pos)}: expected NAME = value, got {snippet!r}")
        name, op = m.group(1), m.group(2)
        pos = m.end()
        tok = _TOKEN.match(text, pos)
        if tok is None:
            raise SainsInputError("kernel file", str(path), f"malformed value for {name} at {where(pos)}")
        values: list[float | str] = []
        fast = _number_list(text, tok.end()) if tok.group("lparen") else None
        if fast is not None:
            values, pos = fast
        elif tok.group("lparen"):
            pos = tok.end()
            while True:
                tok = _TOKEN.match(text, pos)
                if tok is None:
                    raise SainsInputError("kernel file", str(path),
                                          f"malformed list for {name} at {where(pos)}")
                pos = tok.end()
                if tok.group("rparen"):
                    break
                if tok.group("comma") or tok.group("lparen"):
                    if tok.group("lparen"):
                        raise SainsInputError("kernel file", str(path),
                                              f"nested '(' in {name} at {where(pos)}")
                    continue
                values.append(_parse_value(tok))
        elif tok.group("rparen") or tok.group("comma"):
            raise SainsInputError("kernel file", str(path), f"malformed value for {name} at {where(pos)}")
        else:
            values.append(_parse_value(tok))
            pos = tok.end()
        if op == "+=" and name in out:
            out[name] = out[name] + values
        else:
            out[name] = values


#: layout version of the parsed-kernel cache (bump when the parser's output changes)
_KERNEL_CACHE_VERSION = 1


def _kernel_cache_file(digest: str) -> Path:
    """The parsed variables of the kernel whose bytes have ``sha256 = digest`` (JSON, in :func:`cache_dir`)."""
    return cache_dir() / f"kernel-{digest[:32]}-v{_KERNEL_CACHE_VERSION}.json"


def _read_kernel_cache(digest: str) -> dict[str, tuple] | None:
    """The cached parse of a kernel by its content hash, or None (absent, of another content, or damaged:
    anything but a JSON object of lists of numbers and strings)."""
    import json

    try:
        raw = json.loads(_kernel_cache_file(digest).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if not isinstance(raw, dict) or raw.get("sha256") != digest or not isinstance(raw.get("variables"), dict):
        return None
    out = {}
    for name, values in raw["variables"].items():
        if not isinstance(values, list) or not all(type(v) in (float, str) for v in values):
            return None
        out[name] = tuple(values)
    return out


def _write_kernel_cache(digest: str, variables: dict[str, tuple]) -> None:
    import json

    text = json.dumps({"sha256": digest, "variables": variables}, separators=(",", ":"))
    write_cache_file(_kernel_cache_file(digest), lambda fh: fh.write(text.encode("utf-8")))


@lru_cache(maxsize=16)
def _read_cached(path_str: str, mtime_ns: int, size: int) -> dict[str, tuple]:
    """Parse once per (path, mtime, size) in a process, and once per kernel content on this machine: the
    parse is cached on disk (JSON: floats written as their shortest repr read back to the same bits)
    under the sha256 of the file's bytes, so a changed file is parsed again whatever its name and time
    stamps.  pck00008: the parse 5.0-5.6 ms, the cached read 1.7-1.8 ms (the host of a run and the FMUs'
    copy of sains each read it)."""
    import hashlib

    path = Path(path_str)
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise SainsInputError("kernel file", path_str, f"cannot be read ({exc.strerror})") from None
    digest = hashlib.sha256(data).hexdigest()
    cached = _read_kernel_cache(digest)
    if cached is not None:
        return cached
    text = data.decode("latin-1").replace("\r\n", "\n").replace("\r", "\n")  # as a text-mode read
    sections = _data_sections(text)
    if not sections:
        raise SainsInputError("kernel file", path_str, "is not a NAIF text kernel (no \\begindata section)")
    out: dict[str, list] = {}
    for first_line, body in sections:
        _parse_section(path, first_line, body, out)
    variables = {k: tuple(v) for k, v in out.items()}
    _write_kernel_cache(digest, variables)
    return variables


def read_text_kernel(path: str | Path) -> dict[str, tuple]:
    """All variables of a NAIF text kernel, as ``{name: tuple_of_values}``.

    Raises
    ------
    SainsInputError
        If the file is missing, unreadable or malformed.
    """
    p = resolve_kernel(path)
    try:
        st = p.stat()
    except OSError:
        raise SainsInputError("kernel file", str(path), "does not exist") from None
    if not p.is_file():
        raise SainsInputError("kernel file", str(path), "is not a file")
    return _read_cached(str(p), st.st_mtime_ns, st.st_size)
