"""FMU files: reading, checking and unpacking them for the FMU backend (:mod:`orchestrator.fmu_backend`).

:func:`open_fmu` checks an FMU before any run: that the path exists, that it is a zip without
path-traversal entries or excessive sizes, that its model description parses and that it is an FMI
2.0 co-simulation FMU with a binary for this platform (and, for a sains-built FMU, that its GUID is
the hash of its content).  :func:`extract_fmu` unzips it once per content; :func:`open_extracted`
does both and keeps the model description's fields the backend reads beside the extracted files, so
that the same bytes are not parsed again.  :func:`check_interface` compares an FMU's variables with
the interface a system slot needs and names what is missing or mistyped.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import zipfile
from pathlib import Path, PurePosixPath

from sains.errors import SainsInputError

__all__ = ["DESCRIPTION_NAME", "UNZIP_ROOT", "check_interface", "extract_fmu", "open_extracted", "open_fmu"]

UNZIP_ROOT = Path("build") / "unzipped"  #: default; SAINS_UNZIP_DIR overrides


def _unzip_root() -> Path:
    return Path(os.environ.get("SAINS_UNZIP_DIR") or UNZIP_ROOT)


def open_fmu(path: Path):
    """Read and check an FMU file; returns fmpy's ModelDescription."""
    from fmpy import read_model_description

    path = Path(path)
    if not path.exists():
        raise SainsInputError("fmu", str(path), "does not exist")
    if not path.is_file():
        raise SainsInputError("fmu", str(path), "is not a regular file")
    if path.stat().st_size > MAX_FMU_BYTES:
        raise SainsInputError("fmu", str(path), f"is larger than {MAX_FMU_BYTES >> 20} MiB")
    if not zipfile.is_zipfile(path):
        raise SainsInputError("fmu", str(path), "is not an FMU (not a zip archive)")
    try:
        z = zipfile.ZipFile(path)
    except (zipfile.BadZipFile, OSError, ValueError) as exc:
        raise SainsInputError("fmu", str(path), f"is not a readable zip archive ({exc})") from None
    with z:
        infos = z.infolist()
        _check_entries(path, infos)
        names = z.namelist()
        if "modelDescription.xml" not in names:
            raise SainsInputError("fmu", str(path), "is not an FMU (no modelDescription.xml)")
    try:
        md = read_model_description(str(path), validate=False)
    except Exception as exc:  # noqa: BLE001 - any parse failure is the file's fault
        raise SainsInputError("fmu", str(path), f"has an unreadable modelDescription.xml ({exc})") from None
    if md.fmiVersion != "2.0" or md.coSimulation is None:
        raise SainsInputError("fmu", str(path), "must be an FMI 2.0 co-simulation FMU")
    so = f"binaries/linux64/{md.coSimulation.modelIdentifier}.so"
    if so not in names:
        raise SainsInputError("fmu", str(path), f"has no binary for this platform ({so} is missing)")
    if "resources/sains_build.json" in names:
        _check_sains_guid_once(path, md.guid)
    return md


def _digest(path: Path) -> str:
    """sha256 (16 hex digits) of a file's bytes (kept in the unzip root's hash index: fmus.build.file_sha256)."""
    from fmus.build import file_sha256

    return file_sha256(path, _unzip_root())[:16]


def _check_sains_guid_once(path: Path, guid: str) -> None:
    """:func:`_check_sains_guid` once per content on this machine: a check that passed leaves a marker
    named by the file's sha256 and its GUID beside the unzipped FMUs (any change of the file is another
    sha256, and is checked again)."""
    mark = _unzip_root() / ".guid-checked" / f"{_digest(path)}-{hashlib.sha256(guid.encode()).hexdigest()[:16]}"
    if mark.exists():
        return
    _check_sains_guid(path, guid)
    try:
        mark.parent.mkdir(parents=True, exist_ok=True)
        mark.touch()
    except OSError:  # a read-only unzip root: the check runs again next time
        pass


#: bounds of an FMU archive (a sains FMU is 2.6 MB, 60 entries): the file, the entries, their sizes
MAX_FMU_BYTES = 1 << 30
MAX_FMU_ENTRIES = 20000
MAX_ENTRY_BYTES = 256 << 20
MAX_UNZIPPED_BYTES = 1 << 30


def _check_entries(path: Path, infos) -> None:
    """Refuse path traversal, and archives whose entries are too many or too large to extract."""
    if len(infos) > MAX_FMU_ENTRIES:
        raise SainsInputError("fmu", str(path), f"has {len(infos)} entries; at most {MAX_FMU_ENTRIES}")
    total = 0
    for info in infos:
        n = info.filename
        pp = PurePosixPath(n.replace("\\", "/"))
        if pp.is_absolute() or ".." in pp.parts or (len(n) > 1 and n[1] == ":") or "\0" in n:
            raise SainsInputError("fmu", str(path), f"has an unsafe entry {n!r} (path traversal)")
        if info.file_size > MAX_ENTRY_BYTES:
            raise SainsInputError("fmu", str(path), f"has an entry {n!r} of {info.file_size} bytes unpacked; "
                                  f"at most {MAX_ENTRY_BYTES >> 20} MiB")
        total += info.file_size
    if total > MAX_UNZIPPED_BYTES:
        raise SainsInputError("fmu", str(path), f"unpacks to {total} bytes; at most {MAX_UNZIPPED_BYTES >> 20} MiB")


def _check_sains_guid(path: Path, guid: str) -> None:
    """A sains-built FMU's GUID is the hash of its content (fmus.build.content_guid): a different one
    means the FMU was changed after its build."""
    from fmus.build import content_guid

    with zipfile.ZipFile(path) as z:
        entries = {i.filename: z.read(i.filename) for i in z.infolist() if not i.is_dir()}
    entries["documentation/index.html"] = b""  # the build hashes a placeholder: the page quotes the GUID
    want = content_guid(entries)
    if guid != want:
        raise SainsInputError("fmu", str(path), f"has GUID {guid}, not the {want} of its content: the FMU was "
                              "changed after it was built; rebuild it")


#: the file :func:`extract_fmu` writes last into an extraction directory (without it: incomplete)
_EXTRACTED = ".sains-extracted"


def _extract_dir(path: Path, root: Path | None = None) -> Path:
    """Where :func:`extract_fmu` unzips an FMU: named by its stem and the sha256 of its bytes."""
    return Path(root or _unzip_root()).resolve() / f"{path.stem}-{_digest(path)}"


def extract_fmu(path: Path, root: Path | None = None) -> Path:
    """Unzip an FMU once per content (keyed by its sha256); returns the directory."""
    path = Path(path)
    target = _extract_dir(path, root)
    digest = target.name.rsplit("-", 1)[1]
    done = target / _EXTRACTED  # written last: a directory without it is incomplete
    if not done.exists():
        import tempfile
        target.parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=target.name + ".", dir=target.parent))  # private to this process
        with zipfile.ZipFile(path) as z:
            z.extractall(tmp)
        _compile_sources(tmp / "resources")
        (tmp / done.name).write_text(digest + "\n")
        if target.exists() and not done.exists():  # an interrupted extraction: set it aside
            shutil.rmtree(target, ignore_errors=True)
        try:
            tmp.rename(target)
        except OSError:  # another process got there first: use its copy
            shutil.rmtree(tmp, ignore_errors=True)
    return target


#: the model description of an extracted FMU, kept beside its files once :func:`open_fmu` has read and
#: checked it (JSON: the fields the backend reads)
DESCRIPTION_NAME = ".sains-model-description.json"


def open_extracted(path: Path, root: Path | None = None):
    """:func:`open_fmu` and :func:`extract_fmu` of an FMU, the model description read once per content.

    The first time, the FMU is checked and read by :func:`open_fmu`, unzipped, and the fields of its
    description that the backend uses are kept in the extraction directory (:data:`DESCRIPTION_NAME`).
    Later, the same bytes (the same sha256, so the same directory) give that record back without
    parsing the XML again (fmpy's parser took 8 ms an FMU).  Returns (description, directory)."""
    import json
    from types import SimpleNamespace

    path = Path(path)
    if path.is_file():
        target = _extract_dir(path, root)
        keep = target / DESCRIPTION_NAME
        if (target / _EXTRACTED).exists() and keep.is_file():
            try:
                d = json.loads(keep.read_text())
                md = SimpleNamespace(guid=d["guid"], fmiVersion=d["fmiVersion"], modelName=d["modelName"],
                                     coSimulation=SimpleNamespace(modelIdentifier=d["modelIdentifier"]),
                                     modelVariables=[SimpleNamespace(**v) for v in d["modelVariables"]])
                return md, target
            except (OSError, ValueError, KeyError, TypeError):
                pass  # unreadable: read the FMU again
    md = open_fmu(path)
    target = extract_fmu(path, root)
    rec = {"guid": md.guid, "fmiVersion": md.fmiVersion, "modelName": md.modelName,
           "modelIdentifier": md.coSimulation.modelIdentifier,
           "modelVariables": [{"name": v.name, "type": v.type, "valueReference": int(v.valueReference),
                               "causality": v.causality, "variability": v.variability,
                               "unit": getattr(v, "unit", None)} for v in md.modelVariables]}
    import tempfile
    try:
        fd, tmp = tempfile.mkstemp(dir=target, prefix=DESCRIPTION_NAME + ".", suffix=".tmp")
    except OSError:  # a read-only unzip root: read again next time
        return md, target
    try:
        with os.fdopen(fd, "w") as fh:
            json.dump(rec, fh, separators=(",", ":"))
        os.replace(tmp, target / DESCRIPTION_NAME)
    except OSError:
        Path(tmp).unlink(missing_ok=True)
    return md, target


def _compile_sources(resources: Path) -> None:
    """Byte-compile an extracted FMU's Python sources once, with the extraction.

    Every instantiation imports the FMU's own copy of its sources; without ``__pycache__``
    (an environment with ``PYTHONDONTWRITEBYTECODE``, or a directory the run cannot write)
    each one compiles them again.  The cache is tagged by interpreter (``cpython-311``): an
    FMU run by another Python ignores it and compiles as before.  A file that does not
    compile is left to fail at import, where the FMU reports it.
    """
    import compileall

    if resources.is_dir():
        compileall.compile_dir(str(resources), quiet=2, workers=1)


def check_interface(component: str, md, required: dict[str, tuple[str, str]]) -> None:
    """Reject an FMU that lacks a required variable or has it with another type or causality."""
    have = {v.name: v for v in md.modelVariables}
    problems = []
    for name, (typ, causality) in required.items():
        v = have.get(name)
        if v is None:
            problems.append(f"missing {causality} {name}")
        elif v.type != typ:
            problems.append(f"{name} is {v.type}, needs {typ}")
        elif v.causality != causality:
            problems.append(f"{name} is {v.causality}, needs {causality}")
    if problems:
        shown = "; ".join(problems[:6]) + (f"; and {len(problems) - 6} more" if len(problems) > 6 else "")
        raise SainsInputError(f"components.{component}", md.modelName, f"interface mismatch: {shown}")
