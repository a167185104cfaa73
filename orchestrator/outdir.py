"""Where results go: checked paths, sanitised names, fresh directories and writes that follow no links.

* A path a user gives (``--out``, a scenario file) is refused with one line when it holds a
  NUL, a component longer than :data:`NAME_MAX` bytes or more than :data:`PATH_MAX` bytes.
* The default directory ``results/<name>-<UTC stamp>`` uses the scenario name, which
  :func:`check_name` restricts to letters, digits, ``_``, ``-`` and ``.`` (no leading dot,
  at most :data:`SCENARIO_NAME_MAX` characters): it cannot climb out of ``results/``; a
  ``results`` that is a symbolic link is refused (give ``--out``).
* Files are written into a new temporary file of the output directory (``mkstemp``: created
  with O_EXCL, never through an existing name) and renamed over the target, which replaces
  a planted symbolic link instead of writing through it.
"""

from __future__ import annotations

import contextlib
import os
import re
import tempfile
import time
from pathlib import Path

from sains.errors import SainsInputError

__all__ = ["atomic_open", "make_writable_dir", "check_path", "check_name", "default_out", "prepare_out_dir",
           "write_bytes_atomic", "NAME_MAX",
           "PATH_MAX", "SCENARIO_NAME_MAX", "sanitise_name"]

NAME_MAX = 255  #: bytes per path component (Linux NAME_MAX)
PATH_MAX = 4096  #: bytes per path (Linux PATH_MAX)
SCENARIO_NAME_MAX = 100  #: characters of a scenario name (with a 22-character stamp, well inside NAME_MAX)
_NAME = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.\-]*\Z")


def check_path(field: str, path) -> Path:
    """``path`` as a Path, or one clear error (NUL, too long)."""
    text = os.fspath(path)
    if "\0" in text:
        raise SainsInputError(field, text.replace("\0", "\\0"), "must not contain a NUL character")
    raw = os.fsencode(text)
    if len(raw) > PATH_MAX:
        raise SainsInputError(field, text, f"is {len(raw)} bytes long; at most {PATH_MAX}")
    for part in raw.split(b"/"):
        if len(part) > NAME_MAX:
            raise SainsInputError(field, text, f"has a name of {len(part)} bytes; at most {NAME_MAX} per "
                                  "directory or file name")
    return Path(text)


def check_name(name: str, field: str = "scenario scenario.name") -> str:
    """A scenario name usable as a directory name (see the module doc)."""
    if not isinstance(name, str) or len(name) > SCENARIO_NAME_MAX or not _NAME.match(name):
        raise SainsInputError(field, name, f"must be 1-{SCENARIO_NAME_MAX} letters, digits, '_', '-' or '.', "
                              "not starting with '.' or '-'")
    return name


def sanitise_name(text: str) -> str:
    """A name from a file stem: disallowed characters become '_' (then :func:`check_name` holds)."""
    out = re.sub(r"[^A-Za-z0-9_.\-]", "_", text)[:SCENARIO_NAME_MAX]
    if not out or not _NAME.match(out):
        out = ("_" + out)[:SCENARIO_NAME_MAX]
    return out


def default_out(root: Path, name: str) -> Path:
    """``root/<name>-<UTC stamp>[-k]``, a name that does not exist yet."""
    check_name(name, "out name")
    if root.is_symlink():
        raise SainsInputError("out", str(root), "is a symbolic link; give --out DIR for results written there")
    stamp = time.strftime("%Y%m%dT%H%M%SZ", time.gmtime())
    out = root / f"{name}-{stamp}"
    k = 1
    while out.exists() or out.is_symlink():
        out = root / f"{name}-{stamp}-{k}"
        k += 1
    return out


def check_out_dir(out: Path | None, scenario_name: str, results_root: Path = Path("results")) -> Path:
    """The output directory a run would use, refused if it exists and is not empty (earlier results stay
    intact); nothing is made yet (a caller checks it before any other work writes, e.g. an FMU build)."""
    out = default_out(results_root, scenario_name) if out is None else check_path("out", out)
    try:
        busy = out.exists() and (not out.is_dir() or any(out.iterdir()))
    except OSError as exc:
        raise SainsInputError("out", str(out), f"cannot be used ({exc.strerror})") from None
    if busy:
        raise SainsInputError("out", str(out), "already exists and is not empty; choose a new directory "
                              "(earlier results are never overwritten)")
    return out


def prepare_out_dir(out: Path | None, scenario_name: str, results_root: Path = Path("results")) -> Path:
    """A fresh output directory (:func:`check_out_dir`, then made)."""
    return make_writable_dir(check_out_dir(out, scenario_name, results_root))


@contextlib.contextmanager
def atomic_open(path: Path, mode: str = "wb", **kw):
    """A file object on a fresh temporary file beside ``path``, renamed over ``path`` on success
    (removed on failure: a full disk leaves the earlier file intact)."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, mode, **kw) as fh:
            yield fh
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise


def make_writable_dir(path: Path) -> Path:
    """Create ``path`` (and parents) and check that a file can be written in it."""
    path = Path(path)
    try:
        path.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=path, prefix=".write-test"):
            pass
    except OSError as exc:
        raise SainsInputError("out", str(path), f"is not writable ({exc.strerror})") from None
    return path


def write_bytes_atomic(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` through :func:`atomic_open`."""
    with atomic_open(path) as fh:
        fh.write(data)
