"""Build the sains FMUs (pythonfmu), rebuilding only when their sources change.

Each FMU bundles its slave script, the ``sains_fmi`` shell and the whole
``sains`` package (code and run-time data) in ``resources/``, all three under
names suffixed with the build's tag (the first 12 hex digits of the hash of
what all FMUs of a build carry alike, :func:`package_hash`): ``sains_<tag>``,
``sains_fmi_<tag>``, ``<slave>_<tag>``.  FMUs share one ``sys.modules`` per
process, so this is what makes every FMU run the code it carries: two builds of
different sources never share a module, a host with ``sains`` installed never
replaces an FMU's copy, and the FMUs of one build (the six of a system) share
one copy of identical code, imported once (measured: 0.25 s less at the start
of a run with six FMUs, 50 MB less resident).  A preamble put before each
staged slave script keeps that sharing safe when a host deletes the directory
of the FMU whose copy was loaded first (see ``_SHARE_PREAMBLE``).  Its binary is
the status shim of ``fmus/shim`` (compiled here with the system C compiler)
in front of pythonfmu's library, which is shipped beside it as
``<modelIdentifier>_pythonfmu.so``.  A content hash of everything that goes
into an FMU (sources, data, shim, pythonfmu version) is stored in
``resources/sains_build.json`` and beside the FMU; a build is skipped when it
matches.  The GUID is a hash of what the FMU carries (every entry, the model
description without its GUID and generation time), so two builds of the same
sources have the same GUID.

Also written into each FMU: ``resources/requirements.txt`` (the third-party
distributions its code imports, at the versions installed here, for
``pythonfmu deploy`` or ``pip install -r``), ``resources/sains_fmu.txt`` (the
build tag and the Python interpreter that built it, read by the shim when a
native host has no Python) and ``documentation/index.html``.  Builds take a lock on the output directory, so concurrent runs (a
Monte Carlo's workers) build once.
"""

from __future__ import annotations

import fcntl
import hashlib
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
from contextlib import contextmanager
from pathlib import Path

from sains.errors import SainsInputError

__all__ = ["build_dir", "FMU_SCRIPTS", "build_fmu", "build_all", "source_hash", "package_hash", "build_tag",
           "content_guid", "default_experiment", "set_default_experiment", "with_default_experiment",
           "requirements", "DEFAULT_BUILD_DIR", "FMUS_DIR", "PYTHON_LOOKUP"]

FMUS_DIR = Path(__file__).resolve().parent
REPO_DIR = FMUS_DIR.parent
SAINS_DIR = REPO_DIR / "sains"
SHIM_C = FMUS_DIR / "shim" / "sains_fmi_shim.c"
SHELL = FMUS_DIR / "sains_fmi.py"
BUILD_PY = Path(__file__).resolve()
#: how the FMU binary finds a Python when the host process has none (also in documentation/index.html)
PYTHON_LOOKUP = (
    "the environment variable SAINS_FMU_PYTHON (the path of a python executable); else",
    "the interpreter that built the FMU (python= in resources/sains_fmu.txt), if it still exists; else",
    "python3 on PATH.",
)
DEFAULT_BUILD_DIR = Path("build") / "fmus"  #: default; SAINS_BUILD_DIR overrides


def build_dir() -> Path:
    """The FMU build directory: ``$SAINS_BUILD_DIR``, else ``build/fmus``."""
    return Path(os.environ.get("SAINS_BUILD_DIR") or DEFAULT_BUILD_DIR)


#: component name -> slave script (unique module names)
FMU_SCRIPTS = {
    "vehicle": FMUS_DIR / "vehicle_fmu" / "vehicle_fmu.py",
    "imu": FMUS_DIR / "imu_fmu" / "imu_fmu.py",
    "star_sensor": FMUS_DIR / "star_sensor_fmu" / "star_sensor_fmu.py",
    "altimeter": FMUS_DIR / "altimeter_fmu" / "altimeter_fmu.py",
    "odometer": FMUS_DIR / "odometer_fmu" / "odometer_fmu.py",
    "ekf": FMUS_DIR / "sains_ekf_fmu" / "sains_ekf_fmu.py",
    # swap variants (same interfaces as the component they replace)
    "replay_imu": FMUS_DIR / "replay_imu_fmu" / "replay_imu_fmu.py",
    "replay_star_sensor": FMUS_DIR / "replay_star_sensor_fmu" / "replay_star_sensor_fmu.py",
    "replay_altimeter": FMUS_DIR / "replay_altimeter_fmu" / "replay_altimeter_fmu.py",
    "replay_odometer": FMUS_DIR / "replay_odometer_fmu" / "replay_odometer_fmu.py",
    "perfect_imu": FMUS_DIR / "perfect_imu_fmu" / "perfect_imu_fmu.py",
}
STANDARD = ("vehicle", "imu", "star_sensor", "altimeter", "odometer", "ekf")


def _files(root: Path):
    """The files under ``root`` but byte-code caches and temporary files, in the order of their paths'
    parts (that of ``sorted(root.rglob("*"))``, by a walk of the directories: 2.4 -> 0.6 ms for sains)."""
    found = []
    for d, dirs, names in os.walk(root):
        dirs[:] = [x for x in dirs if x != "__pycache__"]
        rel = os.path.relpath(d, root)
        parts = () if rel == "." else tuple(rel.split(os.sep))
        found += [(parts + (n,), os.path.join(d, n)) for n in names if not n.endswith((".pyc", ".tmp"))]
    found.sort()
    return [Path(p) for _, p in found if os.path.isfile(p)]


INDEX_NAME = ".sha256-index.json"  #: the file hashes kept in a directory (see file_sha256)
_INDEXES: dict[str, dict] = {}  # directory -> {absolute path: [dev, ino, size, mtime_ns, ctime_ns, sha256]}
_UNSAVED: set[str] = set()  # the directories whose index has entries not yet written


def _index(directory: Path | None) -> dict:
    key = str(directory)
    idx = _INDEXES.get(key)
    if idx is None:
        idx = {}
        if directory is not None:
            try:  # JSON only; anything unreadable or of another shape is an empty index
                raw = json.loads((Path(directory) / INDEX_NAME).read_text())
                if isinstance(raw, dict):
                    idx = {k: v for k, v in raw.items() if isinstance(v, list) and len(v) == 6
                           and all(isinstance(x, int) for x in v[:5]) and isinstance(v[5], str)}
            except (OSError, ValueError):
                pass
        _INDEXES[key] = idx
    return idx


def save_index(directory: Path | None) -> None:
    """Write the hashes :func:`file_sha256` found for ``directory`` since the index was last written
    (atomically; a read-only or missing directory keeps none, and they are found again next time),
    without those of files that are gone."""
    if directory is None or str(directory) not in _UNSAVED:
        return  # nothing new: an up-to-date run writes nothing
    _UNSAVED.discard(str(directory))
    idx = _index(directory)
    for gone in [k for k in idx if not os.path.exists(k)]:  # files deleted since (temporary builds)
        del idx[gone]
    try:
        fd, tmp = tempfile.mkstemp(dir=directory, prefix=f"{INDEX_NAME}.", suffix=".tmp")
    except OSError:
        return
    try:
        with os.fdopen(fd, "w") as fh:
            json.dump(idx, fh, separators=(",", ":"))
        os.chmod(tmp, 0o644)
        os.replace(tmp, Path(directory) / INDEX_NAME)
    except OSError:
        Path(tmp).unlink(missing_ok=True)


def file_sha256(path: Path | str, index_dir: Path | None = None, save: bool = True) -> str:
    """The hex sha256 of a file's bytes.

    Kept per process, and with ``index_dir`` in a JSON index there (:data:`INDEX_NAME`; none where the
    directory is read-only or not there), trusted while the file's device, inode, size, mtime and ctime
    are those it had when it was hashed: git's rule for its index (a write changes the mtime and the
    ctime; the ctime cannot be set back).  Six FMUs share
    the sains sources (4 MB), and a run checked each FMU file (2.6 MB) twice: 45 ms of a one-second run
    went to hashing bytes that had not changed.  ``save=False`` leaves writing the index to the caller
    (:func:`save_index`), after a batch.
    """
    p = Path(path)
    sig = _signature(p)
    key = os.path.abspath(p)  # the signature tells the file (its device and inode): no need to resolve links
    idx = _index(index_dir)
    hit = idx.get(key)
    if hit is not None and hit[:5] == sig:
        return hit[5]
    digest = hashlib.sha256(p.read_bytes()).hexdigest()
    if _signature(p) == sig:  # not written meanwhile
        idx[key] = sig + [digest]
        _UNSAVED.add(str(index_dir))
        if save:
            save_index(index_dir)
    return digest


def _signature(p: Path) -> list[int]:
    st = os.stat(p)
    return [st.st_dev, st.st_ino, st.st_size, st.st_mtime_ns, st.st_ctime_ns]


def source_hash(name: str, package: str | None = None) -> str:
    """sha256 over every file that goes into the FMU, and the tool versions: the :func:`package_hash`
    (``package``, when the caller has it for several FMUs) and the FMU's own slave script."""
    h = hashlib.sha256((package or package_hash()).encode())
    script = FMU_SCRIPTS[name]
    extra = [p for p in _files(script.parent) if p != script]
    index = build_dir()  # the source files' hashes are kept with the builds
    for p in (script, *extra):
        h.update(f"fmus/{p.relative_to(script.parent.parent)}".encode())
        h.update(bytes.fromhex(file_sha256(p, index, save=False)))
    save_index(index)
    h.update(repr(default_experiment()).encode())
    return h.hexdigest()


def package_hash() -> str:
    """sha256 over what every FMU of a build carries alike: sains, the shell, this script, the shim and
    the tool versions (:func:`source_hash` adds the FMU's own slave script)."""
    from sains.installed import versions

    h = hashlib.sha256()
    named = [(f"fmus/{p.name}", p) for p in (SHELL, BUILD_PY)] + [("fmus/shim/" + SHIM_C.name, SHIM_C)]
    named += [(f"sains/{p.relative_to(SAINS_DIR)}", p) for p in _files(SAINS_DIR)]
    index = build_dir()  # the source files' hashes are kept with the builds
    for rel, p in named:
        h.update(rel.encode())
        h.update(bytes.fromhex(file_sha256(p, index, save=False)))
    save_index(index)
    h.update(versions(["pythonfmu"])["pythonfmu"].encode())
    h.update(sys.version.split()[0].encode())
    return h.hexdigest()


def build_tag(digest: str) -> str:
    """The module-name suffix of one build: 12 hex digits of its package hash (:func:`package_hash`),
    the same for every FMU built from the same sources."""
    return digest[:12]


#: put before each staged slave script (see the module docstring: FMUs of one build share modules)
_SHARE_PREAMBLE = '''# generated by fmus/build.py: the FMUs of one build share the modules sains_{tag} and
# sains_fmi_{tag} in a process (the tag is a hash of their content).  A copy first loaded from a
# directory that is gone (a host unzipped another FMU of this build into a temporary directory and
# deleted it) is set aside and this FMU's own loaded; else the shared packages also look for their
# submodules here.
import os as _os
import sys as _sys


def _share(tag):
    here = _os.path.dirname(_os.path.abspath(__file__))
    names = ("sains_" + tag, "sains_fmi_" + tag)
    pkg = _sys.modules.get(names[0])
    if pkg is None:
        return
    if not _os.path.isdir(list(pkg.__path__)[0]):
        for m in [m for m in _sys.modules if m.split(".")[0] in names]:
            del _sys.modules[m]
        return
    inside = names[0] + "."
    for m, mod in list(_sys.modules.items()):
        if (m == names[0] or m.startswith(inside)) and hasattr(mod, "__path__"):
            own = _os.path.join(here, *m.split("."))
            if own not in mod.__path__ and _os.path.isdir(own):
                mod.__path__.append(own)


_share("{tag}")  # (the names stay: pythonfmu 0.7's class finder failed when they were deleted)

'''


_IMPORT = re.compile(r"^(?P<indent>[ \t]*)(?P<kw>from|import)[ \t]+(?P<mod>sains_fmi|sains)(?P<sub>(?:\.\w+)*)"
                     r"(?P<rest>[ \t].*)?$", re.M)


def _rename_imports(text: str, tag: str, where: str) -> str:
    """Point absolute imports of ``sains``/``sains_fmi`` at the build's tagged names."""
    def sub(m: re.Match) -> str:
        kw, mod, subm, rest = m["kw"], m["mod"], m["sub"], m["rest"] or ""
        new = f"{mod}_{tag}{subm}"
        if kw == "from":
            return f"{m['indent']}from {new}{rest}"
        if rest.strip().startswith("as "):
            return f"{m['indent']}import {new}{rest}"
        if not subm and not rest.strip():
            return f"{m['indent']}import {new} as {mod}"
        raise ValueError(f"{where}: cannot rename the import {m.group(0).strip()!r}: "
                         f"write 'import {mod}{subm} as NAME' or 'from {mod}{subm} import NAME'")
    return _IMPORT.sub(sub, text)


def _stage(name: str, tag: str, into: Path) -> tuple[Path, list[Path]]:
    """Copy the slave script, the shell and sains under the build's tagged names into ``into``."""
    script = FMU_SCRIPTS[name]
    pkg = into / f"sains_{tag}"
    for p in _files(SAINS_DIR):
        dest = pkg / p.relative_to(SAINS_DIR)
        dest.parent.mkdir(parents=True, exist_ok=True)
        if p.suffix == ".py":
            dest.write_text(_rename_imports(p.read_text(), tag, str(p)))
        else:
            shutil.copyfile(p, dest)
    shell = into / f"sains_fmi_{tag}.py"
    shell.write_text(_rename_imports(SHELL.read_text(), tag, str(SHELL)))
    slave = into / f"{script.stem}_{tag}.py"
    slave.write_text(_SHARE_PREAMBLE.format(tag=tag) + _rename_imports(script.read_text(), tag, str(script)))
    return slave, [pkg, shell]


def _imports_of(path: Path) -> set[str]:
    """Every module an import statement of ``path`` names (function-level imports included), absolute."""
    import ast  # (the build's imports: not loaded by a run that finds its FMUs up to date)
    tree = ast.parse(path.read_text())
    rel = path.relative_to(SAINS_DIR.parent).with_suffix("").parts if path.is_relative_to(SAINS_DIR) else ()
    package = list(rel[:-1])
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[: len(package) - node.level + 1]
                mod = ".".join([*base, *([node.module] if node.module else [])])
                out.add(mod)
                out.update(f"{mod}.{a.name}" for a in node.names)
            else:
                out.add(node.module)
                out.update(f"{node.module}.{a.name}" for a in node.names)
    return out


def _sains_files(parts: list[str]) -> list[Path]:
    """The files importing ``sains.<parts>`` runs: the package __init__s and the longest module prefix."""
    out = []
    for k in range(len(parts) + 1):
        cand = SAINS_DIR.joinpath(*parts[:k])
        if (cand / "__init__.py").is_file():
            out.append(cand / "__init__.py")
        elif k and cand.with_suffix(".py").is_file():
            out.append(cand.with_suffix(".py"))
            break
        else:
            break
    return out


def requirements(name: str) -> list[str]:
    """``dist==version`` for every third-party distribution the FMU's code can import.

    The closure of import statements (module- and function-level) from the slave script
    through ``sains_fmi`` and ``sains``; pythonfmu is left out (the FMU carries its own copy).
    """
    import importlib.metadata as md

    dists = md.packages_distributions()
    todo = [FMU_SCRIPTS[name], SHELL]
    seen: set[Path] = set()
    third: set[str] = set()
    while todo:
        p = todo.pop()
        if p in seen:
            continue
        seen.add(p)
        for mod in _imports_of(p):
            top = mod.split(".")[0]
            if top == "sains":
                todo.extend(_sains_files(mod.split(".")[1:]))
            elif top in ("sains_fmi", "pythonfmu") or top in sys.stdlib_module_names:
                continue
            elif top in dists:
                third.update(dists[top])
    return sorted(f"{d}=={md.version(d)}" for d in third)


def _interpreter() -> str:
    """This interpreter's path, spelled one way: ``python3`` (else ``python``) of its directory when that is
    the same file (a venv's python, python3 and python3.11 are one interpreter, and a build recorded
    whichever name started the process: two builds of the same sources differed)."""
    exe = sys.executable
    folder = os.path.dirname(exe)
    for name in ("python3", "python"):
        candidate = os.path.join(folder, name)
        try:
            if os.path.samefile(candidate, exe):
                return candidate
        except OSError:
            continue
    return exe


def _fmu_record(tag: str) -> str:
    """resources/sains_fmu.txt: read by the shim (one key=value a line)."""
    return (f"tag={tag}\npython={_interpreter()}\n"
            f"python_version={sys.version_info.major}.{sys.version_info.minor}\n")


_DEFAULT_EXPERIMENT = re.compile(rb"[ \t]*<DefaultExperiment\b[^>]*/>[ \t]*\r?\n?")


def default_experiment() -> tuple[float, float, float]:
    """(startTime, stopTime, stepSize) of a built FMU: the defaults of a scenario's [scenario] section."""
    from orchestrator.schema import SYSTEM_SECTIONS

    s = SYSTEM_SECTIONS["scenario"]
    return 0.0, float(s["duration_s"].default), float(s["step_size_s"].default)


def set_default_experiment(md_xml: bytes, start_s: float, stop_s: float, step_s: float) -> bytes:
    """The model description with its DefaultExperiment (FMI 2.0 section 2.2.5) replaced."""
    md_xml = _DEFAULT_EXPERIMENT.sub(b"", md_xml)
    el = (f'\t<DefaultExperiment startTime="{float(start_s)!r}" stopTime="{float(stop_s)!r}" '
          f'stepSize="{float(step_s)!r}"/>\n').encode()
    # schema order: ... LogCategories, DefaultExperiment, VendorAnnotations, ModelVariables ...
    at = min(i for i in (md_xml.find(b"<VendorAnnotations"), md_xml.find(b"<ModelVariables")) if i >= 0)
    line = md_xml.rfind(b"\n", 0, at) + 1
    return md_xml[:line] + el + md_xml[line:]


def with_default_experiment(src: Path, dest: Path, start_s: float, stop_s: float, step_s: float) -> Path:
    """Copy the FMU ``src`` to ``dest`` with a scenario's DefaultExperiment (same GUID: see content_guid)."""
    import zipfile
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dest, "w", zipfile.ZIP_DEFLATED) as zout:
        for item in zin.infolist():
            data = zin.read(item.filename)
            if item.filename == "modelDescription.xml":
                data = set_default_experiment(data, start_s, stop_s, step_s)
            zout.writestr(item, data)
    return dest


def content_guid(entries: dict[str, bytes]) -> str:
    """A GUID from what the FMU carries: every entry, the model description without its GUID, time and
    DefaultExperiment (a default for the host, not part of the model: an exported copy keeps the GUID)."""
    import uuid
    h = hashlib.sha256()
    for n in sorted(entries):
        data = entries[n]
        if n == "modelDescription.xml":
            data = re.sub(rb'(guid|generationDateAndTime)="[^"]*"', rb'\1=""', data)
            data = _DEFAULT_EXPERIMENT.sub(b"", data)
        h.update(n.encode() + b"\0" + hashlib.sha256(data).digest())
    return "{" + str(uuid.UUID(bytes=h.digest()[:16], version=4)) + "}"


def _documentation(md_xml: bytes, reqs: list[str], name: str, tag: str) -> str:
    import html
    import xml.etree.ElementTree as ET

    root = ET.fromstring(md_xml)
    e = html.escape
    rows = []
    for sv in root.iter("ScalarVariable"):
        typ = next(iter(sv))
        rows.append("<tr>" + "".join(f"<td>{e(x or '')}</td>" for x in (
            sv.get("name"), typ.tag, sv.get("causality", "local"), sv.get("variability", "continuous"),
            typ.get("unit"), typ.get("start"), sv.get("description"))) + "</tr>")
    req = "".join(f"<li><code>{e(r)}</code></li>" for r in reqs) or "<li>none beyond the standard library</li>"
    lookup = "".join(f"<li>{e(x)}</li>" for x in PYTHON_LOOKUP)
    ident = root.find("CoSimulation").get("modelIdentifier")
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>{e(root.get("modelName"))}</title>
<style>body{{font-family:sans-serif;max-width:70em}} td,th{{border:1px solid #ccc;padding:2px 6px}}
table{{border-collapse:collapse}}</style></head><body>
<h1>{e(root.get("modelName"))} ({e(name)})</h1>
<p>{e(root.get("description") or "")}</p>
<p>FMI 2.0 co-simulation FMU of the sains project (stellar-aided inertial navigation), version
{e(root.get("version") or "")}, GUID <code>{e(root.get("guid"))}</code>, build tag <code>{e(tag)}</code>.
The model is Python code (pythonfmu 0.7) carried in <code>resources/</code> under the build-tagged names
<code>sains_{e(tag)}</code> and <code>sains_fmi_{e(tag)}</code> (the tag is a hash of their content): it never
uses another copy of sains installed in the host or loaded by another FMU, but for the identical copy of
another FMU of the same build, loaded once per process.</p>
<h2>Platforms</h2>
<p><code>binaries/linux64/{e(ident)}.so</code> (tested: fmpy, libcosim, ecos and a plain C host).
<code>binaries/win64</code> holds pythonfmu's stock DLL only, untested: it needs the host to provide Python.
No darwin64 binary.</p>
<h2>Runtime needs</h2>
<p>A CPython {sys.version_info.major}.{sys.version_info.minor} with these distributions
(<code>resources/requirements.txt</code>; <code>pip install -r resources/requirements.txt</code> or
<code>pythonfmu deploy -f {e(name)}.fmu</code>):</p><ul>{req}</ul>
<h2>Hosting</h2>
<p>In a Python host (fmpy, libcosimpy, ecospy...) the FMU runs in the host's interpreter, which must have the
distributions above. In a native host (C, C++), the FMU starts its own interpreter when the process has none:
it loads that Python's shared library (libpython, with RTLD_GLOBAL) and its <code>sys.path</code>.
The Python is looked up in this order:</p><ol>{lookup}</ol>
<p>It must be built with a shared libpython (<code>sysconfig.get_config_var("Py_ENABLE_SHARED")</code> is 1, or
Debian's <code>libpython3.X</code> package installed). Every failure (no Python, no libpython, a missing
distribution) is reported through the FMI logger callback and <code>fmi2Instantiate</code> returns NULL.
The interpreter the FMU starts is never finalised (it lives until the process exits).</p>
<h2>Variables</h2>
<table><tr><th>name</th><th>type</th><th>causality</th><th>variability</th><th>unit</th><th>start</th>
<th>description</th></tr>
{chr(10).join(rows)}
</table></body></html>
"""


@contextmanager
def _locked(directory: Path):
    directory.mkdir(parents=True, exist_ok=True)
    with open(directory / ".build.lock", "w") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


def _compile_shim(out: Path) -> None:
    import fmpy

    headers = Path(fmpy.__file__).resolve().parent / "c-code"
    cc = os.environ.get("CC") or shutil.which("gcc") or shutil.which("cc")
    if not cc:
        raise SainsInputError("C compiler", "gcc", "is needed to build the FMU binaries (the status shim); "
                              "install gcc or set CC")
    cmd = [cc, "-shared", "-fPIC", "-O2", "-Wall", "-Wno-format-truncation", f"-I{headers}", str(SHIM_C), "-o", str(out), "-ldl", "-lpthread"]
    res = subprocess.run(cmd, capture_output=True, text=True)
    if res.returncode:
        raise RuntimeError(f"compiling the FMU shim failed: {' '.join(cmd)}\n{res.stderr}")


def build_fmu(name: str, out_dir: Path = DEFAULT_BUILD_DIR, force: bool = False,
              package: str | None = None) -> Path:
    """Build one FMU into ``out_dir/<name>.fmu`` (skipped if up to date).  ``package``: the
    :func:`package_hash` of these sources, when the caller builds several FMUs (hashed once)."""
    if name not in FMU_SCRIPTS:
        raise SainsInputError("fmu", name, "allowed values are " + ", ".join(FMU_SCRIPTS))
    out_dir = Path(out_dir)
    dest = out_dir / f"{name}.fmu"
    stamp = out_dir / f"{name}.fmu.sha256"
    package = package or package_hash()
    digest = source_hash(name, package)
    if not _installed_pythonfmu_loaded():
        if not force and _up_to_date(dest, stamp, digest):
            return dest
        # this process runs FMUs: its `pythonfmu` is the copy bundled in an FMU's resources,
        # which has no binaries; build with the installed pythonfmu in a fresh interpreter
        # (passing on this process's slave script and sains directory, which a caller may have replaced)
        res = subprocess.run([sys.executable, "-m", "fmus.build", name, str(out_dir.resolve()),
                              "--script", str(FMU_SCRIPTS[name]), "--sains-dir", str(SAINS_DIR)]
                             + (["--force"] if force else []), capture_output=True, text=True, cwd=str(REPO_DIR))
        if res.returncode:
            raise RuntimeError(f"building {name} in a subprocess failed:\n{res.stderr}")
        return dest
    with _locked(out_dir):
        if not force and _up_to_date(dest, stamp, digest):
            return dest
        import zipfile

        from pythonfmu import FmuBuilder

        tag = build_tag(package)
        with tempfile.TemporaryDirectory(prefix=f"sains_{name}_") as tmp:
            tmp = Path(tmp)
            src = tmp / "src"
            src.mkdir()
            script, project = _stage(name, tag, src)
            sys.path.insert(0, str(src))
            dont_write = sys.dont_write_bytecode
            sys.dont_write_bytecode = True
            try:
                raw = FmuBuilder.build_FMU(script, dest=tmp / "raw.fmu", project_files=project,
                                           canGetAndSetFMUstate=True, canSerializeFMUstate=True,
                                           needsExecutionTool=True, canHandleVariableCommunicationStepSize=True)
            finally:
                sys.dont_write_bytecode = dont_write
                sys.path.remove(str(src))
                for mod in [m for m in sys.modules if m.endswith(f"_{tag}") or f"_{tag}." in m]:
                    del sys.modules[mod]  # the staged copy is about to be deleted
            shim = tmp / "shim.so"
            _compile_shim(shim)
            final = tmp / f"{name}.fmu"
            with zipfile.ZipFile(raw) as zin:
                md_xml = set_default_experiment(zin.read("modelDescription.xml"), *default_experiment())
                ident = md_xml.decode().split('modelIdentifier="', 1)[1].split('"', 1)[0]
                if f"binaries/linux64/{ident}.so" not in zin.namelist():  # never stamp an FMU without binaries
                    import pythonfmu
                    raise RuntimeError(f"pythonfmu imported from {Path(pythonfmu.__file__).parent} has no "
                                       "binaries (a copy bundled in an FMU?): build in a fresh process")
                entries: dict[str, bytes] = {}
                for item in zin.infolist():
                    if "__pycache__/" in item.filename or item.is_dir():
                        continue
                    data = zin.read(item.filename)
                    if item.filename == f"binaries/linux64/{ident}.so":
                        entries[f"binaries/linux64/{ident}_pythonfmu.so"] = data
                        entries[item.filename] = shim.read_bytes()
                    else:
                        entries[item.filename] = data
            reqs = requirements(name)
            entries["resources/requirements.txt"] = "".join(r + "\n" for r in reqs).encode()
            entries["resources/sains_fmu.txt"] = _fmu_record(tag).encode()
            entries["resources/sains_build.json"] = json.dumps(
                {"component": name, "model_identifier": ident, "source_sha256": digest, "tag": tag,
                 "packages": {"sains": f"sains_{tag}", "sains_fmi": f"sains_fmi_{tag}",
                              "slave": script.stem}}, indent=1).encode()
            entries["documentation/index.html"] = b""  # hashed as a placeholder: it quotes the GUID
            guid = content_guid(entries)
            md_xml = re.sub(rb'guid="[^"]*"', f'guid="{guid}"'.encode(), md_xml, count=1)
            entries["modelDescription.xml"] = md_xml
            entries["documentation/index.html"] = _documentation(md_xml, reqs, name, tag).encode()
            order = ["modelDescription.xml"] + sorted(n for n in entries if n != "modelDescription.xml")
            with zipfile.ZipFile(final, "w", zipfile.ZIP_DEFLATED) as zout:
                for n in order:
                    info = zipfile.ZipInfo(n, date_time=(1980, 1, 1, 0, 0, 0))
                    info.compress_type = zipfile.ZIP_DEFLATED
                    info.external_attr = 0o644 << 16
                    zout.writestr(info, entries[n])
            _replace_from(final.read_bytes(), dest)  # a fresh temporary file: never through a planted link
            _replace_from(f"{digest} {file_sha256(dest, dest.parent)}\n".encode(), stamp)
    return dest


def _up_to_date(dest: Path, stamp: Path, digest: str) -> bool:
    """The FMU is the one built from these sources: the stamp names the source hash and the sha256 of
    the FMU file itself (a planted FMU, or one changed after its build, is rebuilt)."""
    try:
        if dest.is_symlink() or stamp.is_symlink() or not (dest.is_file() and stamp.is_file()):
            return False
        if stamp.stat().st_size > 1024:
            return False
        fields = stamp.read_text().split()
        return len(fields) == 2 and fields[0] == digest and fields[1] == file_sha256(dest, dest.parent)
    except (OSError, UnicodeDecodeError):
        return False


def _replace_from(data: bytes, dest: Path) -> None:
    """Write ``data`` to a new temporary file beside ``dest`` and rename it over ``dest``."""
    fd, tmp = tempfile.mkstemp(dir=dest.parent, prefix=f".{dest.name}.")
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        os.chmod(tmp, 0o644)
        os.replace(tmp, dest)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _installed_pythonfmu_loaded() -> bool:
    """True unless this process imported pythonfmu from an FMU's resources (no binaries there)."""
    mod = sys.modules.get("pythonfmu")
    if mod is None:
        return True
    return (Path(mod.__file__).resolve().parent / "resources" / "binaries").is_dir()


def build_all(out_dir: Path = DEFAULT_BUILD_DIR, names=STANDARD, force: bool = False) -> dict[str, Path]:
    package = package_hash()
    return {n: build_fmu(n, out_dir, force, package) for n in names}


if __name__ == "__main__":  # python -m fmus.build NAME OUT_DIR [--force] [--script PATH] [--sains-dir DIR]
    import argparse

    _ap = argparse.ArgumentParser(prog="python -m fmus.build")
    _ap.add_argument("name")
    _ap.add_argument("out_dir", type=Path)
    _ap.add_argument("--force", action="store_true")
    _ap.add_argument("--script", type=Path, help="slave script to use instead of FMU_SCRIPTS[name]")
    _ap.add_argument("--sains-dir", type=Path, help="sains package directory to bundle instead of ./sains")
    _a = _ap.parse_args()
    if _a.script:
        FMU_SCRIPTS[_a.name] = _a.script.resolve()
    if _a.sains_dir:
        SAINS_DIR = _a.sains_dir.resolve()
    build_fmu(_a.name, _a.out_dir, force=_a.force)
