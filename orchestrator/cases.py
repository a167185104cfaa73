"""The paper's cases: the built-in scenarios whose ``[scenario]`` table names a figure of the paper.

The scenario files are the one list: a built-in scenario with ``paper_figure = "Figure N"`` and
``paper_sigma_horizontal_m`` is a paper case, and one with ``beyond_paper_of = "<paper case>"``
goes beyond that case (indexing, roving: issue 10) and is set beside it in the report.  The files
are read with :mod:`tomllib` directly (only those keys, the name, the traverse legs and the truth's
deflection error), so this does not depend on the scenario schema.
"""

from __future__ import annotations

import re
import tomllib
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

from .scenario import SCENARIO_DIR

__all__ = ["PaperCase", "paper_cases", "BeyondCase", "beyond_cases"]


@dataclass(frozen=True)
class PaperCase:
    name: str  #: the built-in scenario
    figure: str  #: "Figure N"
    sigma_horizontal_m: float  #: the paper's final horizontal 1-sigma

    @property
    def figure_number(self) -> int:
        return int(re.search(r"\d+", self.figure).group())

    @property
    def sigma_text(self) -> str:
        """The paper's value as the paper prints it: "1.4 km", "300 m"."""
        x = self.sigma_horizontal_m
        return f"{x / 1000:g} km" if x >= 1000 else f"{x:g} m"


@dataclass(frozen=True)
class BeyondCase:
    name: str  #: the built-in scenario
    paper_case: str  #: the paper case it goes beyond
    moves: bool  #: a traverse (``[[traverse.legs]]``), not a stationary vehicle
    world: str  #: "gravity known to 1 arcsec" (the stated assumption) or "independent" (the _gmm3 twins)


@lru_cache(maxsize=4)
def _read(scenario_dir: Path) -> tuple[tuple[PaperCase, ...], tuple[BeyondCase, ...]]:
    cases, beyond = [], []
    for path in sorted(scenario_dir.glob("*.toml")):
        with open(path, "rb") as fh:
            data = tomllib.load(fh)
        s = data.get("scenario", {})
        if s.get("paper_figure"):
            cases.append(PaperCase(path.stem, s["paper_figure"], float(s["paper_sigma_horizontal_m"])))
        if s.get("beyond_paper_of"):
            known = "deflection_error_sigma_arcsec" in data.get("truth", {})
            beyond.append(BeyondCase(path.stem, s["beyond_paper_of"], bool(data.get("traverse", {}).get("legs")),
                                     "gravity known to 1 arcsec" if known else "independent"))
    cases.sort(key=lambda c: c.figure_number)
    names = {c.name for c in cases}
    for b in beyond:
        if b.paper_case not in names:
            raise ValueError(f"scenario {b.name}: beyond_paper_of = {b.paper_case!r} is not a paper case "
                             f"({', '.join(sorted(names))})")
    order = {c.name: k for k, c in enumerate(cases)}
    beyond.sort(key=lambda b: (b.moves, b.world != "gravity known to 1 arcsec", order[b.paper_case]))
    return tuple(cases), tuple(beyond)


def paper_cases(scenario_dir: Path = SCENARIO_DIR) -> tuple[PaperCase, ...]:
    """The paper cases among the built-in scenarios, in figure order."""
    return _read(Path(scenario_dir))[0]


def beyond_cases(scenario_dir: Path = SCENARIO_DIR) -> tuple[BeyondCase, ...]:
    """The scenarios that go beyond a paper case: stationary indexed ones first, then traverses."""
    return _read(Path(scenario_dir))[1]
