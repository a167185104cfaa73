"""A run's figures, drawn by a helper process that imports matplotlib while the run goes on.

Importing matplotlib and setting up the first figure take about 0.4 s: half of a short run's
start (``orchestrate mars_mimu --duration-s 1``).  ``orchestrate SCENARIO`` therefore starts this
module as a second process (``python -m orchestrator.figures``) before it loads the scenario.  The
helper imports matplotlib and, unless the request is already waiting, draws a throw-away figure (the
fonts and the renderer set up) on another core while the run goes on, then waits for one line on its
standard input: JSON naming the output directory, the written time series, its plotted columns, the
title and the scenario.  It draws :func:`draw_run_figures` from that file, the same function and the
same columns as the run would itself, prints ``ok`` and exits.  The request names files and a title:
no code comes from it.

When the helper cannot start, fails or is gone, the run draws the figures itself (nothing is lost)
and says so in one line.  The helper writes nothing but the figures of the run's output directory
(atomically, as the run does).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

__all__ = ["FigureHelper", "draw_run_figures", "PLOT_COLUMNS"]

#: the columns the run's figures read from its time series
PLOT_COLUMNS = ("time_s", "distance_true_m", "error_horizontal_m", "sigma_horizontal_m",
                *(f"{k}_{a}_m" for k in ("error", "sigma") for a in ("north", "east", "up")))

_ROOT = Path(__file__).resolve().parents[1]  # the directory holding this orchestrator package
_TIMEOUT_S = 300.0  # a figure of PLOT_MAX_ROWS rows draws in well under a second


def draw_run_figures(out_dir: Path, series_path: Path, columns: list[str], title: str, name: str) -> None:
    """``position_errors.png`` (the form of the paper's Figures 2-6) and, for a traverse,
    ``error_vs_distance.png``, from the plotted ``columns`` of the written time series (a run longer
    than :data:`~orchestrator.stream.PLOT_MAX_ROWS` records is drawn every k-th row)."""
    from .results import plot_position_errors
    from .stream import PLOT_MAX_ROWS, read_columns

    table = read_columns(Path(series_path), columns, PLOT_MAX_ROWS)
    plot_position_errors(Path(out_dir) / "position_errors.png", table, title)
    if table.get("distance_true_m", [0.0])[-1] > 0.0:  # a traverse: against distance too
        from .traverse import plot_vs_distance
        plot_vs_distance(Path(out_dir) / "error_vs_distance.png", table, name)


class FigureHelper:
    """The helper process of one run (see the module's text).  :meth:`draw` hands it the figures;
    :meth:`close` ends it (a run that draws nothing, a user error, an interrupt)."""

    def __init__(self):
        env = dict(os.environ)
        env["PYTHONPATH"] = os.pathsep.join([str(_ROOT)] + ([env["PYTHONPATH"]] if env.get("PYTHONPATH") else []))
        try:
            self._proc: subprocess.Popen | None = subprocess.Popen(
                [sys.executable, "-m", "orchestrator.figures"], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                stderr=subprocess.PIPE, env=env)
        except OSError as exc:
            self._proc = None
            self._why = f"it could not start ({exc})"

    def draw(self, out_dir: Path, series_path: Path, columns: list[str], title: str, name: str) -> str | None:
        """Draw :func:`draw_run_figures` in the helper; None when it has, else why not (the caller
        then draws them itself)."""
        proc = self._proc
        if proc is None:
            return self._why
        request = json.dumps({"out_dir": str(out_dir), "series": str(series_path), "columns": list(columns),
                              "title": title, "name": name})
        try:
            out, err = proc.communicate(request.encode() + b"\n", timeout=_TIMEOUT_S)
        except (OSError, ValueError, subprocess.TimeoutExpired) as exc:
            self.close()
            return f"it did not answer ({type(exc).__name__})"
        finally:
            self._proc = None
        if proc.returncode == 0 and out.strip() == b"ok":
            return None
        last = (err.decode(errors="replace").strip().splitlines() or [f"exit status {proc.returncode}"])[-1]
        return f"it failed: {last}"

    def close(self) -> None:
        """End the helper if it is still running (it has drawn nothing)."""
        proc, self._proc = self._proc, None
        self._why = "it was closed"
        if proc is not None:
            if proc.poll() is None:
                proc.kill()
            proc.communicate()


def _request_waiting() -> bool:
    """Whether the run has already sent its request (a short run ends before matplotlib's import does):
    then the warm-up figure, 40-50 ms, would only delay the real one."""
    if os.name != "posix":
        return False  # select takes no pipes elsewhere: warm up as before
    import select

    try:
        return bool(select.select([sys.stdin], [], [], 0.0)[0])
    except (OSError, ValueError):
        return False


def _serve() -> int:
    """The helper's side: set matplotlib up, then draw the one request on standard input."""
    import io
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # a Ctrl-C is the run's to handle: it then asks, or closes

    from .results import new_figure

    fig = new_figure((2, 2))  # matplotlib imported
    if not _request_waiting():  # the run goes on: set the fonts and the renderer up meanwhile
        fig.subplots(3, 1, sharex=True)[0].plot([0.0, 1.0], [0.0, 1.0], label="x")
        fig.savefig(io.BytesIO(), format="png", dpi=20)
    line = sys.stdin.readline()
    if not line.strip():
        return 0  # the run ended without figures
    req = json.loads(line)
    draw_run_figures(Path(req["out_dir"]), Path(req["series"]), [str(c) for c in req["columns"]],
                     str(req["title"]), str(req["name"]))
    print("ok", flush=True)
    return 0


def _main() -> None:
    """The helper process: :func:`_serve`, then an exit without the interpreter's teardown (its figures
    are written and renamed, its answer flushed; the run waits for the exit, and tearing matplotlib's
    objects down took it 86-161 ms, median 141, against 12 ms for this exit)."""
    code = _serve()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)


if __name__ == "__main__":
    _main()
