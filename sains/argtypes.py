"""Command-line argument types shared by the ``sains`` and ``orchestrate`` tools.

Each converter rejects a bad value with one line naming the option, the value
and what is allowed; :class:`OneLineParser` prints argparse's own errors as
one line and exits with status 2.
"""

from __future__ import annotations

import argparse
import math

__all__ = ["EXIT_USAGE", "OneLineParser", "finite_float", "positive_float", "integer", "positive_int",
           "nonnegative_int"]

EXIT_USAGE = 2


class OneLineParser(argparse.ArgumentParser):
    """argparse with a one-line error and exit status 2."""

    def error(self, message: str):
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message}\n")


def _number(name: str, cast, ok, allowed: str):
    def conv(text: str):
        try:
            v = cast(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name}={text!r}: {allowed}") from None
        if not ok(v):
            raise argparse.ArgumentTypeError(f"{name}={text!r}: {allowed}")
        return v
    return conv


def finite_float(name: str):
    return _number(name, float, math.isfinite, "must be a finite number")


def positive_float(name: str):
    return _number(name, float, lambda v: math.isfinite(v) and v > 0, "must be a positive number")


def integer(name: str):
    return _number(name, int, lambda v: True, "must be an integer")


def positive_int(name: str):
    return _number(name, int, lambda v: v >= 1, "must be a positive integer")


def nonnegative_int(name: str):
    return _number(name, int, lambda v: v >= 0, "must be a non-negative integer")
