"""The paper's cases: the built-in scenarios whose ``[scenario]`` table names a figure of the paper.

The scenario files are the one list: a built-in scenario with ``paper_figure = "Figure N"`` and
``paper_sigma_horizontal_m`` is a paper case.  The files are read with :mod:`tomllib` directly
(only those two keys and the name), so this does not depend on the scenario schema.
"""

from __future__ import annotations

import re
import tomllib
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

from .scenario import SCENARIO_DIR

__all__ = ["PaperCase", "paper_cases"]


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


@lru_cache(maxsize=4)
def _read(scenario_dir: Path) -> tuple[PaperCase, ...]:
    cases = []
    for path in sorted(scenario_dir.glob("*.toml")):
        with open(path, "rb") as fh:
            s = tomllib.load(fh).get("scenario", {})
        if s.get("paper_figure"):
            cases.append(PaperCase(path.stem, s["paper_figure"], float(s["paper_sigma_horizontal_m"])))
    return tuple(sorted(cases, key=lambda c: c.figure_number))


def paper_cases(scenario_dir: Path = SCENARIO_DIR) -> tuple[PaperCase, ...]:
    """The paper cases among the built-in scenarios, in figure order."""
    return _read(Path(scenario_dir))
