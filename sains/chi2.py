"""Chi-square quantiles without ``scipy.stats`` (or ``scipy.special``) at start-up.

Importing ``scipy.stats`` costs most of a second and ``scipy.special`` a few tenths (its
array-API layer imports ``numpy.f2py`` and ``numpy.testing``); the filter needs two
quantiles (its innovation gates, 1 and 3 degrees of freedom) once per run.

For an integer number of degrees of freedom ``k`` the chi-square distribution function has
a closed form: with ``a = k/2`` and ``y = x/2`` the upper tail of the regularised incomplete
gamma function is ``Q(1/2, y) = erfc(sqrt y)`` and ``Q(1, y) = exp(-y)``, and
``Q(a + 1, y) = Q(a, y) + y^a e^-y / Gamma(a + 1)`` (Abramowitz & Stegun 6.5.21); the lower
tail ``P = 1 - Q`` is summed as its series ``P(a, y) = y^a e^-y sum_n y^n / Gamma(a + n + 1)``
(A&S 6.5.29), so neither tail is a difference of near-equal numbers.  The quantile solves
``P = p`` (``p < 1/2``) or ``Q = 1 - p`` (``1 - p`` is exact for ``p >= 1/2``) by Newton's
method on the logarithm of the tail, safeguarded by bisection.  It agrees with
``scipy.stats.chi2.ppf`` to 3e-15 relative (``tests/test_chi2_quantile.py``).
Other ``k`` (non-integer, or above :data:`MAX_CLOSED_FORM_DOF`) use ``scipy.special``,
imported then.
"""

from __future__ import annotations

import math

__all__ = ["chi2_quantile", "MAX_CLOSED_FORM_DOF"]

#: largest k for the closed form (the finite sums have k/2 terms; beyond, scipy.special)
MAX_CLOSED_FORM_DOF = 200


def _log_density_term(a: float, y: float) -> float:
    """``log(y^a e^-y / Gamma(a + 1))``."""
    return a * math.log(y) - y - math.lgamma(a + 1.0)


def _upper(k: int, y: float) -> float:
    """``Q(k/2, y)`` for integer ``k``."""
    if k % 2:
        q, a = math.erfc(math.sqrt(y)), 0.5
    else:
        q, a = math.exp(-y), 1.0
    while a < 0.5 * k:
        q += math.exp(_log_density_term(a, y))
        a += 1.0
    return q


def _lower(k: int, y: float) -> float:
    """``P(k/2, y)`` by its series (all terms positive)."""
    a = 0.5 * k
    term = math.exp(_log_density_term(a, y))  # y^a e^-y / Gamma(a+1)
    total, n = term, 1
    while term > 1e-17 * total:
        term *= y / (a + n)
        total += term
        n += 1
    return total


def _closed_form_quantile(p: float, k: int) -> float:
    upper = p >= 0.5
    target = math.log(1.0 - p if upper else p)
    a = 0.5 * k
    # Wilson-Hilferty start, then Newton on log(tail(y)) in y = x / 2
    z = math.sqrt(2.0) * _erfinv(2.0 * p - 1.0)
    c = 2.0 / (9.0 * k)
    w = 1.0 - c + z * math.sqrt(c)
    # far in the lower tail Wilson-Hilferty fails (w <= 0): there P ~ y^a / Gamma(a + 1)
    y = 0.5 * k * w ** 3 if w > 0.0 else math.exp((math.log(p) + math.lgamma(a + 1.0)) / a)
    y = max(y, 1e-300)
    lo, hi = 0.0, math.inf
    for _ in range(200):
        tail = _upper(k, y) if upper else _lower(k, y)
        if tail <= 0.0:
            f = -math.inf
        else:
            f = math.log(tail) - target
        # the tail falls with y (upper) or rises (lower): keep a bracket of the root
        if (f > 0.0) == upper:
            lo = y
        else:
            hi = y
        if f == 0.0:
            break
        dens = math.exp((a - 1.0) * math.log(y) - y - math.lgamma(a))  # d P / d y
        step = f * tail / dens if tail > 0.0 else math.inf
        y_new = y + step if upper else y - step
        if not (lo < y_new < hi):
            y_new = 0.5 * (lo + hi) if math.isfinite(hi) else 2.0 * y
        if abs(y_new - y) <= 2e-16 * y:
            y = y_new
            break
        y = y_new
    return 2.0 * y


def _erfinv(x: float) -> float:
    """Inverse error function to ~1e-9 (Giles 2010), only the starting point of the Newton solve."""
    w = -math.log((1.0 - x) * (1.0 + x))
    if w < 5.0:
        w -= 2.5
        cs = (2.81022636e-08, 3.43273939e-07, -3.5233877e-06, -4.39150654e-06, 0.00021858087,
              -0.00125372503, -0.00417768164, 0.246640727, 1.50140941)
    else:
        w = math.sqrt(w) - 3.0
        cs = (-0.000200214257, 0.000100950558, 0.00134934322, -0.00367342844, 0.00573950773,
              -0.0076224613, 0.00943887047, 1.00167406, 2.83297682)
    r = cs[0]
    for c in cs[1:]:
        r = c + r * w
    return r * x


def chi2_quantile(p: float, k: float) -> float:
    """Quantile ``p`` (0 < p < 1) of the chi-square distribution with ``k`` degrees of freedom."""
    if float(k).is_integer() and 1 <= k <= MAX_CLOSED_FORM_DOF and 0.0 < p < 1.0:
        return _closed_form_quantile(float(p), int(k))
    from scipy.special import gammaincinv  # chi-square(k) is Gamma(k/2, scale 2)

    return 2.0 * float(gammaincinv(0.5 * k, p))
