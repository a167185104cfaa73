"""Modelica unit expressions: parse the unit strings of the block ports into SI base-unit exponents.

FMI 2.0 (section 2.2.2) and SSP 1.0 recommend Modelica unit syntax for unit names and give
each unit a ``BaseUnit`` of integer exponents of kg, m, s, A, K, mol, cd and rad.  The grammar
is the one of the Modelica Language Specification, chapter "Unit Expressions"::

    unit-expression  = unit-numerator [ "/" unit-denominator ]
    unit-numerator   = "1" | unit-factors | "(" unit-expression ")"
    unit-denominator = unit-factor | "(" unit-expression ")"
    unit-factors     = unit-factor [ "." unit-factors ]
    unit-factor      = unit-operand [ unit-exponent ]
    unit-exponent    = [ "+" | "-" ] ( UNSIGNED-INTEGER | "(" UNSIGNED-INTEGER "/" UNSIGNED-INTEGER ")" )

so a root power spectral density is written with a rational exponent, ``m/(s2.Hz(1/2))``; the
decimal exponent ``Hz0.5`` and a second ``/`` are not unit expressions.  Only the symbols the
ports use (and the SI base units) are known here, without prefixes: the ports are SI.
"""

from __future__ import annotations

import re
from fractions import Fraction

__all__ = ["BASE_SYMBOLS", "SYMBOLS", "parse_unit", "base_unit"]

#: the BaseUnit attributes of FMI 2.0 / SSP 1.0, in schema order
BASE_SYMBOLS = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")

#: unit symbol -> exponents of the base units (SI brochure, 9th edition, tables 2 and 4)
SYMBOLS: dict[str, dict[str, int]] = {
    **{b: {b: 1} for b in BASE_SYMBOLS},
    "Hz": {"s": -1},  # hertz = s^-1
    "N": {"kg": 1, "m": 1, "s": -2},  # newton = kg m s^-2
}

_FACTOR = re.compile(r"([A-Za-z]+)(?:([+-]?)(?:(\d+)|\((\d+)/(\d+)\)))?")


class _Parser:
    def __init__(self, text: str):
        self.text, self.pos = text, 0

    def fail(self, why: str):
        raise ValueError(f"unit {self.text!r} is not a Modelica unit expression: {why} at character {self.pos}")

    def peek(self) -> str:
        return self.text[self.pos:self.pos + 1]

    def expression(self) -> dict[str, Fraction]:
        num = self.numerator()
        if self.peek() == "/":
            self.pos += 1
            den = self.denominator()
            for k, v in den.items():
                num[k] = num.get(k, Fraction(0)) - v
        return num

    def numerator(self) -> dict[str, Fraction]:
        if self.peek() == "(":
            return self.group()
        if self.peek() == "1":
            self.pos += 1
            return {}
        out = self.factor()
        while self.peek() == ".":
            self.pos += 1
            for k, v in self.factor().items():
                out[k] = out.get(k, Fraction(0)) + v
        return out

    def denominator(self) -> dict[str, Fraction]:
        return self.group() if self.peek() == "(" else self.factor()

    def group(self) -> dict[str, Fraction]:
        self.pos += 1
        inner = self.expression()
        if self.peek() != ")":
            self.fail("')' expected")
        self.pos += 1
        return inner

    def factor(self) -> dict[str, Fraction]:
        m = _FACTOR.match(self.text, self.pos)
        if not m:
            self.fail("a unit symbol expected")
        sym, sign, whole, p, q = m.groups()
        if sym not in SYMBOLS:
            self.fail(f"unknown unit symbol {sym!r}")
        if p and int(q) == 0:
            self.fail("zero denominator")
        exp = Fraction(int(whole)) if whole else Fraction(int(p), int(q)) if p else Fraction(1)
        exp = -exp if sign == "-" else exp
        self.pos = m.end()
        return {k: v * exp for k, v in SYMBOLS[sym].items()}


def parse_unit(unit: str) -> dict[str, Fraction]:
    """Base-unit exponents of a Modelica unit expression (zero exponents left out); ValueError if invalid."""
    p = _Parser(unit)
    out = p.expression()
    if p.pos != len(unit):
        p.fail("unexpected text")
    return {k: v for k, v in out.items() if v != 0}


def base_unit(unit: str) -> dict[str, int] | None:
    """The FMI/SSP ``BaseUnit`` exponents of ``unit``, or None when one is not an integer.

    The BaseUnit attributes are ``xs:int`` in both schemas, so a root PSD (m s^-3/2, rad s^-1/2)
    cannot be given one; its unit is still declared, with its exact Modelica name.
    """
    exps = parse_unit(unit)
    if any(v.denominator != 1 for v in exps.values()):
        return None
    return {k: int(exps[k]) for k in BASE_SYMBOLS if k in exps}
