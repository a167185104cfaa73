"""sains.installed.versions against importlib.metadata, the authority it replaces for speed."""

from __future__ import annotations

import importlib.metadata as md
import sys

from sains.installed import versions


def test_every_installed_distribution_has_importlib_metadatas_version():
    names = sorted({d.metadata["Name"] for d in md.distributions() if d.metadata["Name"]})
    assert len(names) > 20  # the test environment: numpy, scipy, fmpy, pythonfmu, pytest, ...
    want = {n: md.version(n) for n in names}
    assert versions(names) == want
    # spelled otherwise (case, '_' for '-'), and a name that is not installed
    assert versions(["NumPy", "skyfield_data", "no-such-distribution-sains"]) == {
        "NumPy": md.version("numpy"), "skyfield_data": md.version("skyfield-data")}


def test_the_first_directory_on_the_path_wins_as_in_importlib(tmp_path, monkeypatch):
    first, second = tmp_path / "a", tmp_path / "b"
    for d, v in ((first, "9.9.1"), (second, "1.0")):
        info = d / f"shadowed_pkg-{v}.dist-info"
        info.mkdir(parents=True)
        (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: shadowed-pkg\nVersion: {v}\n\nbody\n")
    monkeypatch.setattr(sys, "path", [str(first), str(second)] + sys.path)
    assert versions(["shadowed-pkg"]) == {"shadowed-pkg": md.version("shadowed-pkg")} == {"shadowed-pkg": "9.9.1"}
