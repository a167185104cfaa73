"""``orchestrate report``: the five cases, the budget and (optionally) a Monte Carlo study in one page.

A short report (60 s, in-process) with a stand-in for ``orchestrator.montecarlo.run_study`` (the real
study is tested with the Monte Carlo code): report.html is self-contained (base64 PNGs), report.md links
the figures beside it, and both carry the five case names, the paper's numbers, the floors, the
budget tables, the seeds and the commands.
"""

from __future__ import annotations

import base64
import json
import re
import shutil
from pathlib import Path

import pytest

from orchestrator.cases import beyond_cases, paper_cases
from orchestrator.cli import cmd_report
from orchestrator.report import make_report
from sains.errors import SainsInputError

CASES = paper_cases()
BEYOND = beyond_cases()
#: the paper's horizontal 1-sigma as printed in Figures 2-6
PAPER = ("1.4 km", "400 m", "1.2 km", "300 m", "50 m")


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    out = tmp_path_factory.mktemp("rep") / "r"
    calls = []

    def fake_run_study(scenario, n_runs, out_dir, workers=None, duration_s=None, backend="fmu"):
        calls.append({"scenario": scenario, "n_runs": n_runs, "workers": workers, "duration_s": duration_s,
                      "backend": backend})
        out_dir = Path(out_dir)
        out_dir.mkdir(parents=True)
        for png in ("ensemble_errors.png", "anees.png"):
            shutil.copy(out / "mars_ln100s" / "position_errors.png", out_dir / png)
        final = {a: {"mean_error_m": 1.5, "sample_std_m": 200.0, "mean_sigma_m": 210.0} for a in ("north", "east")}
        final["up"] = {"mean_error_m": 0.001, "sample_std_m": 0.03, "mean_sigma_m": 0.031}
        return {"scenario": scenario, "runs": n_runs, "final": final, "anees": 2.9, "anees_95_lower": 2.1,
                "anees_95_upper": 4.0, "anees_inside_band_fraction_of_time": 0.97}

    with pytest.MonkeyPatch.context() as mp:
        import orchestrator.montecarlo as mc
        mp.setattr(mc, "run_study", fake_run_study)
        assert cmd_report(["--duration-s", "60", "--backend", "inprocess", "--monte-carlo", "3",
                           "--out", str(out)]) == 0
    return out, calls


def test_report_files_hold_the_cases_and_the_paper_values(report):
    out, _ = report
    html = (out / "report.html").read_text()
    md = (out / "report.md").read_text()
    for text in (html, md):
        for c in CASES:
            assert c.name in text and c.figure in text
        for v in PAPER:
            assert v in text
        for s in ("floor R·σ_b/g", "generalised floor", "Table 3 form", "Table 4 form", "8.1780e-10", "85.3 %",
                  "orchestrate report --duration-s 60", "orchestrate mars_ln100s_bias_div10 --duration-s 60 --seed 1",
                  "numpy"):
            assert s in text, s
    for c in CASES:
        s = json.loads((out / c.name / "summary.json").read_text())
        assert s["final"]["time_s"] == pytest.approx(60.0)
        assert f"{s['analytic_floor']['north_m']:.0f} m north" in md


def test_html_is_self_contained(report):
    out, _ = report
    html = (out / "report.html").read_text()
    imgs = re.findall(r'src="data:image/png;base64,([A-Za-z0-9+/=]+)"', html)
    # Figures 2-6, the study's two plots and each beyond-the-paper case's position errors (at 60 s the
    # traverses have not driven yet, so they have no error-against-distance plot)
    assert len(imgs) == 5 + 2 + len(BEYOND)
    assert all(base64.b64decode(b[:64])[:8] == b"\x89PNG\r\n\x1a\n" for b in imgs)
    assert "<img" in html and 'src="' not in html.replace('src="data:image/png;base64,', "")


def test_markdown_links_the_figures_beside_it(report):
    out, _ = report
    md = (out / "report.md").read_text()
    links = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", md)
    assert len(links) == 7 + len(BEYOND)
    assert all((out / link).is_file() for link in links)
    assert "mars_mimu/position_errors.png" in links


def test_beyond_the_paper_beside_its_cases(report):
    """Each indexed and traverse scenario is run and set beside its paper case, and the indexed
    scenario's budget is compared with the paper case's, row by row."""
    out, _ = report
    md = (out / "report.md").read_text()
    sec = md[md.index("## Beyond the paper: indexing and roving"):md.index("## Reproducibility")]
    assert len(BEYOND) >= 8 and {b.paper_case for b in BEYOND} <= {c.name for c in CASES}
    for b in BEYOND:
        s = json.loads((out / b.name / "summary.json").read_text())
        assert s["final"]["time_s"] == pytest.approx(60.0)
        assert f"| `{b.name}` | `{b.paper_case}` |" in sec
        assert f"orchestrate {b.name} --duration-s 60 --seed 1" in sec
    xb = json.loads((out / "budget_mars_ln100s_indexed" / "budget.json").read_text())
    assert xb["scenario"] == "mars_ln100s_indexed" and abs(max(xb["sum_minus_total_relative"].values())) < 1e-6
    assert "What dominates once the bias is gone: mars_ln100s against mars_ln100s_indexed" in sec
    assert "Position error budget: mars_ln100s_indexed" in sec


def test_a_beyond_case_must_name_a_paper_case(tmp_path):
    (tmp_path / "p.toml").write_text('[scenario]\nname = "p"\npaper_figure = "Figure 2"\n'
                                     'paper_sigma_horizontal_m = 300.0\n')
    (tmp_path / "x.toml").write_text('[scenario]\nname = "x"\nbeyond_paper_of = "q"\n')
    with pytest.raises(ValueError, match="beyond_paper_of = 'q' is not a paper case"):
        beyond_cases(tmp_path)


def test_monte_carlo_called_through_its_interface(report):
    out, calls = report
    assert calls == [{"scenario": "mars_ln100s", "n_runs": 3, "workers": 2, "duration_s": 60.0,
                      "backend": "inprocess"}]
    md = (out / "report.md").read_text()
    assert "Monte Carlo consistency: mars_ln100s, 3 runs" in md and "[2.100, 4.000]" in md


def test_report_without_monte_carlo(report, tmp_path):
    out, _ = report
    summaries = {n: json.loads((out / n / "summary.json").read_text()) for n in (c.name for c in CASES)}
    budget = json.loads((out / "budget" / "budget.json").read_text())
    meta = {"utc": "2000-01-01T00:00:00Z", "command": "orchestrate report", "wall_s": 0.0,
            "backend": "inprocess", "duration_text": "60 s", "versions": {}, "mc_command": None}
    for n in summaries:  # the figures live beside the report
        (tmp_path / n).mkdir()
        shutil.copy(out / n / "position_errors.png", tmp_path / n)
    html, md = make_report(tmp_path, summaries, budget, None, meta)
    assert "Monte Carlo" not in md.read_text() and md.read_text().count("![") == 5
    assert html.read_text().count("data:image/png;base64,") == 5


def test_bad_arguments_are_one_line(report, capsys):
    out, _ = report
    with pytest.raises(SystemExit) as ex:
        cmd_report(["--monte-carlo", "0"])
    assert ex.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "monte-carlo" in err
    with pytest.raises(SainsInputError) as exc:
        cmd_report(["--out", str(out), "--backend", "inprocess"])  # never overwrites a report
    assert "\n" not in str(exc.value)
