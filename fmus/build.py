"""Build the sains FMUs (pythonfmu), rebuilding only when their sources change.

Each FMU bundles its slave script, the ``sains_fmi`` shell and the whole
``sains`` package (code and run-time data) in ``resources/``.  Its binary is
the status shim of ``fmus/shim`` (compiled here with the system C compiler)
in front of pythonfmu's library, which is shipped beside it as
``<modelIdentifier>_pythonfmu.so``.  A content hash of everything that goes
into an FMU (sources, data, shim, pythonfmu version) is stored in
``resources/sains_build.json`` and beside the FMU; a build is skipped when it
matches.  Builds take a lock on the output directory, so concurrent runs (a
Monte Carlo's workers) build once.
"""

from __future__ import annotations

import fcntl
import hashlib
import json
import os
import shutil
import subprocess
import sys
import tempfile
import zipfile
from contextlib import contextmanager
from pathlib import Path

from sains.errors import SainsInputError

__all__ = ["build_dir", "FMU_SCRIPTS", "build_fmu", "build_all", "source_hash", "DEFAULT_BUILD_DIR", "FMUS_DIR"]

FMUS_DIR = Path(__file__).resolve().parent
REPO_DIR = FMUS_DIR.parent
SAINS_DIR = REPO_DIR / "sains"
SHIM_C = FMUS_DIR / "shim" / "sains_fmi_shim.c"
SHELL = FMUS_DIR / "sains_fmi.py"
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
    for p in sorted(root.rglob("*")):
        if p.is_file() and "__pycache__" not in p.parts and not p.name.endswith((".pyc", ".tmp")):
            yield p


def source_hash(name: str) -> str:
    """sha256 over every file that goes into the FMU, and the tool versions."""
    import importlib.metadata as md

    h = hashlib.sha256()
    script = FMU_SCRIPTS[name]
    extra = [p for p in _files(script.parent) if p != script]
    for p in [script, SHELL, SHIM_C, *extra, *_files(SAINS_DIR)]:
        rel = p.relative_to(REPO_DIR) if p.is_relative_to(REPO_DIR) else p.relative_to(script.parent.parent)
        h.update(str(rel).encode())
        h.update(hashlib.sha256(p.read_bytes()).digest())
    h.update(md.version("pythonfmu").encode())
    h.update(sys.version.split()[0].encode())
    return h.hexdigest()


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
    cmd = [cc, "-shared", "-fPIC", "-O2", "-Wall", f"-I{headers}", str(SHIM_C), "-o", str(out), "-ldl"]
    res = subprocess.run(cmd, capture_output=True, text=True)
    if res.returncode:
        raise RuntimeError(f"compiling the FMU shim failed: {' '.join(cmd)}\n{res.stderr}")


def build_fmu(name: str, out_dir: Path = DEFAULT_BUILD_DIR, force: bool = False) -> Path:
    """Build one FMU into ``out_dir/<name>.fmu`` (skipped if up to date)."""
    if name not in FMU_SCRIPTS:
        raise SainsInputError("fmu", name, "allowed values are " + ", ".join(FMU_SCRIPTS))
    out_dir = Path(out_dir)
    dest = out_dir / f"{name}.fmu"
    stamp = out_dir / f"{name}.fmu.sha256"
    digest = source_hash(name)
    if not _installed_pythonfmu_loaded():
        if not force and dest.exists() and stamp.exists() and stamp.read_text().strip() == digest:
            return dest
        # this process runs FMUs: its `pythonfmu` is the copy bundled in an FMU's resources,
        # which has no binaries; build with the installed pythonfmu in a fresh interpreter
        res = subprocess.run([sys.executable, "-m", "fmus.build", name, str(out_dir.resolve())] + (["--force"] if force else []),
                             capture_output=True, text=True, cwd=str(REPO_DIR))
        if res.returncode:
            raise RuntimeError(f"building {name} in a subprocess failed:\n{res.stderr}")
        return dest
    with _locked(out_dir):
        if not force and dest.exists() and stamp.exists() and stamp.read_text().strip() == digest:
            return dest
        from pythonfmu import FmuBuilder

        script = FMU_SCRIPTS[name]
        for p in (str(FMUS_DIR), str(script.parent)):
            if p not in sys.path:
                sys.path.insert(0, p)
        with tempfile.TemporaryDirectory(prefix=f"sains_{name}_") as tmp:
            tmp = Path(tmp)
            raw = FmuBuilder.build_FMU(script, dest=tmp / "raw.fmu", project_files=[SAINS_DIR, SHELL],
                                       canGetAndSetFMUstate=True, canSerializeFMUstate=True,
                                       needsExecutionTool=True, canHandleVariableCommunicationStepSize=True)
            shim = tmp / "shim.so"
            _compile_shim(shim)
            final = tmp / f"{name}.fmu"
            with zipfile.ZipFile(raw) as zin, zipfile.ZipFile(final, "w", zipfile.ZIP_DEFLATED) as zout:
                md_xml = zin.read("modelDescription.xml").decode()
                ident = md_xml.split('modelIdentifier="', 1)[1].split('"', 1)[0]
                if f"binaries/linux64/{ident}.so" not in zin.namelist():  # never stamp an FMU without binaries
                    import pythonfmu
                    raise RuntimeError(f"pythonfmu imported from {Path(pythonfmu.__file__).parent} has no "
                                       "binaries (a copy bundled in an FMU?): build in a fresh process")
                for item in zin.infolist():
                    data = zin.read(item.filename)
                    if item.filename == f"binaries/linux64/{ident}.so":
                        zout.writestr(f"binaries/linux64/{ident}_pythonfmu.so", data)
                        zout.write(shim, f"binaries/linux64/{ident}.so")
                    else:
                        zout.writestr(item, data)
                zout.writestr("resources/sains_build.json", json.dumps(
                    {"component": name, "model_identifier": ident, "source_sha256": digest}, indent=1))
            tmp_dest = dest.with_suffix(".fmu.tmp")
            shutil.copyfile(final, tmp_dest)
            tmp_dest.replace(dest)
            stamp.write_text(digest + "\n")
    return dest


def _installed_pythonfmu_loaded() -> bool:
    """True unless this process imported pythonfmu from an FMU's resources (no binaries there)."""
    mod = sys.modules.get("pythonfmu")
    if mod is None:
        return True
    return (Path(mod.__file__).resolve().parent / "resources" / "binaries").is_dir()


def build_all(out_dir: Path = DEFAULT_BUILD_DIR, names=STANDARD, force: bool = False) -> dict[str, Path]:
    return {n: build_fmu(n, out_dir, force) for n in names}


if __name__ == "__main__":  # python -m fmus.build NAME OUT_DIR [--force]
    _args = [a for a in sys.argv[1:] if a != "--force"]
    build_fmu(_args[0], Path(_args[1]), force="--force" in sys.argv[1:])
