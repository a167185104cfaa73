"""The figure helper (orchestrator/figures.py): the figures it draws are the run's own, byte for byte,
and when it is gone the run draws them itself and says so."""

from __future__ import annotations

import time

from orchestrator.figures import PLOT_COLUMNS, FigureHelper, draw_run_figures
from orchestrator.run import run_scenario
from orchestrator.scenario import load_scenario


def _written(tmp_path, name="mars_mimu", duration_s=30.0):
    scn = load_scenario(name).with_overrides(duration_s=duration_s)
    out = tmp_path / "run"
    res = run_scenario(scn, out, backend="inprocess", plot=False)
    return scn, out, res


def test_the_helper_draws_the_figures_the_run_draws_itself(tmp_path):
    """From the same written time series and columns, the helper's position_errors.png has the bytes
    of the one drawn in this process."""
    scn, out, res = _written(tmp_path)
    columns = [c for c in PLOT_COLUMNS if c in res.table]
    series = out / "timeseries.csv"
    here, there = tmp_path / "here", tmp_path / "there"
    here.mkdir()
    there.mkdir()
    helper = FigureHelper()
    assert helper.draw(there, series, columns, "mars_mimu: a title", scn.name) is None
    draw_run_figures(here, series, columns, "mars_mimu: a title", scn.name)
    a, b = (here / "position_errors.png").read_bytes(), (there / "position_errors.png").read_bytes()
    assert len(a) > 10_000 and a == b
    assert sorted(p.name for p in there.iterdir()) == ["position_errors.png"]  # nothing else written


def test_a_run_whose_helper_is_gone_draws_its_figures_itself_and_says_why(tmp_path, capsys):
    scn = load_scenario("mars_mimu").with_overrides(duration_s=5.0)
    helper = FigureHelper()
    helper._proc.kill()
    run_scenario(scn, tmp_path / "run", backend="inprocess", figures=helper)
    assert (tmp_path / "run" / "position_errors.png").stat().st_size > 10_000
    err = capsys.readouterr().err
    assert "the figure helper did not draw the figures (it failed" in err and "drawing them here" in err


def test_a_helper_closed_without_a_request_ends_and_draws_nothing(tmp_path):
    helper = FigureHelper()
    proc = helper._proc
    time.sleep(0.2)  # part-way through its matplotlib import
    helper.close()
    assert proc.poll() is not None
    assert helper.draw(tmp_path, tmp_path / "none.csv", ["time_s"], "t", "n") == "it was closed"
    assert list(tmp_path.iterdir()) == []


def test_the_helper_starts_before_the_run_imports_numpy():
    """``orchestrate SCENARIO`` starts the figure helper as soon as its arguments are parsed, so that
    matplotlib's import (0.25-0.45 s here) runs beside the run's own imports: the parser and the helper's
    start must not import numpy or the blocks (the hardware-in-the-loop default port comes from
    orchestrator.hil_ports, not orchestrator.hil, which imported them and held the helper back 0.13-0.15 s)."""
    import subprocess
    import sys

    code = ("import sys, orchestrator.cli as c, orchestrator.figures\n"
            "c._run_parser().parse_args(['mars_mimu'])\n"
            "print(sorted(m for m in sys.modules if m.split('.')[0] in ('numpy', 'scipy', 'matplotlib') "
            "or m.startswith('sains.blocks')))\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert r.stdout.strip() == "[]", r.stdout
