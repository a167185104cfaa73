"""SIGINT and SIGTERM during a run: finish the current step, save, and exit 130 / 143.

:class:`StopOnSignal` replaces the two handlers, for the duration of a run, by one that
only notes the signal; the run loop checks the note after each step and raises
:class:`Interrupted` there, between steps, where every component is consistent.  The
default handler would raise KeyboardInterrupt wherever the main thread is, including
inside an FMU's Python (pythonfmu then reports an error and the run was lost).  A second
signal while the first is being handled interrupts at once.  Outside the main thread
(a Dask worker) the handlers are left alone.
"""

from __future__ import annotations

import signal
import threading

__all__ = ["Interrupted", "StopOnSignal", "EXIT_SIGNAL"]

#: exit status after a signal: 128 + its number (the shell's convention)
EXIT_SIGNAL = {signal.SIGINT: 130, signal.SIGTERM: 143}


class Interrupted(Exception):
    """The run was stopped by a signal between two steps."""

    def __init__(self, signum: int):
        self.signum = signum
        super().__init__(signal.Signals(signum).name)


class StopOnSignal:
    def __init__(self):
        self.signum: int | None = None
        self._saved: dict = {}

    def _note(self, signum, frame) -> None:
        if self.signum is not None:  # a second signal: stop now
            raise KeyboardInterrupt
        self.signum = signum

    def __enter__(self) -> "StopOnSignal":
        if threading.current_thread() is threading.main_thread():
            for s in EXIT_SIGNAL:
                self._saved[s] = signal.signal(s, self._note)
        return self

    def __exit__(self, *exc) -> None:
        for s, h in self._saved.items():
            signal.signal(s, h)
        self._saved.clear()
