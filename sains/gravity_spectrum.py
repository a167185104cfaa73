"""Degree variances of a gravity field: the omitted-field deflection, a fitted power law, a synthetic tail.

Part of issue 9 ("an independent truth"): the simulated world evaluates a
high-degree field (optionally extended by a synthetic tail), the filter a
low-degree one, and the filter's two deflection states get the RMS of what
its field omits as their prior sigma.

Degree variance and the omitted deflection (closed form)
=======================================================
For fully normalized coefficients (4-pi, the geodesy convention of
:mod:`sains.gravity`) the degree variance is::

    sigma_n^2 = sum_{m=0..n} (C_nm^2 + S_nm^2)

and the degree-n part ``T_n`` of ``V = GM/r sum_n (R/r)^n Y_n`` has the
sphere average ``<T_n^2> = (GM/r)^2 (R/r)^(2n) sigma_n^2`` (the Pbar_nm
average to 1).  The surface gradient of a degree-n harmonic obeys
``<|grad_s Y_n|^2> = n (n+1) <Y_n^2>`` (Green's identity on the sphere, Y_n
an eigenfunction of the Laplace-Beltrami operator with eigenvalue
``-n(n+1)``; e.g. Heiskanen & Moritz 1967, sec. 1-14 and 2-22), so the global
RMS of the horizontal gravity disturbance of degree n at radius r is::

    delta_g_h,n = GM/r^2 (R/r)^n sqrt(n (n+1) sigma_n^2)

and the deflection of the vertical is that divided by the gravity ``g``;
with ``g = GM/r^2`` the RMS deflection of the degrees ``L_f+1 .. L_t``::

    theta_rms^2 = sum_{n=L_f+1..L_t} (R/r)^(2n) n (n+1) sigma_n^2

For a statistically isotropic field each horizontal component (north xi,
east eta) carries half of that variance.  (For one realization the split is
only approximately even: a zonal term, for example, has no east component.)
Checked against a direct average of the deflection differences computed by
:class:`sains.gravity.GravityModel` over a Gauss-Legendre grid of sites
(tests/test_gravity_spectrum.py; benchmarks/bench_truth_gravity.py
``--omitted`` for the degree 5 vs 120 GMM-3 case).

The power law and the synthetic tail
====================================
Above the resolved degrees the degree variance of a planet's field follows
a power law (Kaula 1966, "Theory of Satellite Geodesy", sec. 2.5: per
coefficient ``K/n^2``, i.e. ``sigma_n^2 ~ (2n+1) K^2 / n^4``).  Here the law
``sigma_n^2 = K n^(-beta)`` is fitted by least squares in log-log over the
file's *signal-dominated* upper degrees: where the file gives coefficient
uncertainties (GMM-3), the window is the last ``n_fit`` degrees (default 40)
whose signal power is at least ``signal_to_error`` (default 10) times the
error power ``sum_m (sigma_C^2 + sigma_S^2)``.  For GMM-3 that is degrees
46-85 (degree 85 is the last with signal/error >= 10; above ~95 the error
power exceeds the signal and the file's power flattens, an artifact of the
solution's a-priori constraint and noise), and the fit gives beta = 4.05,
K = 1.37e-6 (residual scatter 0.2 in log power).  Files without uncertainties (LP165P, the truncated GRGM1200L)
need the window given explicitly.

:func:`make_tail` draws, from a seeded generator, Gaussian coefficients
``C_nm, S_nm ~ N(0, law(n) / (2n+1))`` (``S_n0 = 0``, so ``2n+1``
coefficients per degree whose sum of squares over ``law(n)/(2n+1)`` is
chi-square with 2n+1 degrees of freedom) for degrees ``n_file+1 ..
degree_max``; :func:`field_with_tail` appends them to the file's field as a
:class:`~sains.gravity.GravityField` that :class:`~sains.gravity.GravityModel`
evaluates like any other.

Choosing the tail's degree
--------------------------
With ``beta > 3`` the deflection variance of the law, ``~ K n^(2-beta)`` per
degree, converges, but slowly for GMM-3 (``n^-2.05``): the tail's share up
to degree L of the law's whole deflection variance beyond the file
(19.2" RMS magnitude) is about ``1 - (L/121)^(-1.05)`` -- 41 % at L = 200,
68 % at 360 (15.9"), 85 % at 720, 92 % at 1400 (``law_deflection_rms_rad``).  The
cost of one direct evaluation grows as L^2 (0.3 ms at 120, 0.5-0.6 ms at 165, 2-8 ms at 360 on the shared 2-core machine,
see benchmarks/bench_truth_gravity.py).  The default ``DEFAULT_TAIL_DEGREE
= 360`` (half-wavelength pi R / L = 30 km on Mars, 15 km on the Moon: the
scale of the region a rover samples in a run; shorter wavelengths change
the deflection along a traverse rather than bias it) bounds the cost at a
few ms per evaluation, which :class:`sains.gravity_cache.CachedGravity`
pays only once per site or grid node.  :func:`tail_degree_for_fraction`
and :func:`law_deflection_rms_rad` give the degree for another share and
the RMS left beyond any degree, so the choice is stated with its remainder.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from pathlib import Path
from typing import NamedTuple

import numpy as np

from .errors import SainsInputError
from .gravity import FIELD_KEYS, GravityField, load_field

__all__ = [
    "degree_variance", "error_degree_variance", "omitted_deflection_rms_rad", "OmittedDeflection",
    "DegreeVarianceLaw", "fit_degree_variance_law", "law_deflection_rms_rad",
    "tail_degree_for_fraction", "TailCoefficients", "make_tail", "field_with_tail",
    "DEFAULT_TAIL_DEGREE", "DEFAULT_FIT_DEGREES", "DEFAULT_SIGNAL_TO_ERROR", "auto_deflection_sigma_rad",
]

_DATA_DIR = Path(__file__).resolve().parent / "data"

DEFAULT_TAIL_DEGREE = 360  # half-wavelength 30 km on Mars; 2-8 ms per direct evaluation (see module docstring)
DEFAULT_FIT_DEGREES = 40  # number of upper signal-dominated degrees in the fit window (the brief's 30-50)
DEFAULT_SIGNAL_TO_ERROR = 10.0  # signal power >= 10x error power per degree = "signal dominated" (S/N 3.2 in amplitude)


def degree_variance(field: GravityField | str) -> np.ndarray:
    """``sigma_n^2 = sum_m (C_nm^2 + S_nm^2)`` for ``n = 0 .. field.n_max`` (dimensionless).

    Fully normalized coefficients; ``sigma_0^2 = C_00^2 = 1``.
    """
    fld = field if isinstance(field, GravityField) else load_field(field)
    return np.sum(fld.C**2 + fld.S**2, axis=1)


def _resolve_path(key_or_path) -> Path:
    key = str(key_or_path).strip().lower()
    if key in FIELD_KEYS:
        return _DATA_DIR / FIELD_KEYS[key]["file"]
    return Path(key_or_path).expanduser()


def error_degree_variance(key_or_path: str | Path) -> np.ndarray | None:
    """Error degree variance ``sum_m (sigma_C^2 + sigma_S^2)`` from a SHADR file's columns 5-6.

    Returns an array indexed by degree (``n = 0 .. file maximum``), or None
    when the file carries no uncertainties (a GMAT ``.cof`` file such as
    LP165P, or all-zero sigma columns such as the GRGM1200L copy).
    ``key_or_path`` is a :func:`sains.gravity.load_field` key or a path.
    """
    path = _resolve_path(key_or_path)
    if path.suffix.lower() == ".cof":
        return None
    try:
        text = path.read_text(encoding="ascii")
    except OSError as exc:
        raise SainsInputError("gravity field", str(key_or_path), f"cannot be read ({exc.strerror})") from None
    lines = [ln for ln in text.splitlines() if ln.strip()]
    rows = []
    for ln in lines[1:]:  # the first record is the SHADR header
        f = [x.strip() for x in ln.split(",")]
        if len(f) < 6:
            continue
        try:
            rows.append((int(f[0]), float(f[4].replace("D", "E")), float(f[5].replace("D", "E"))))
        except ValueError:
            raise SainsInputError(path.name, ln.strip(), "expected l, m, C, S, sigma_C, sigma_S") from None
    if not rows:
        return None
    n_max = max(r[0] for r in rows)
    err = np.zeros(n_max + 1)
    for n, sc, ss in rows:
        err[n] += sc * sc + ss * ss
    return err if np.any(err > 0.0) else None


class OmittedDeflection(NamedTuple):
    """RMS deflection of the vertical omitted by a truncated field (radians)."""

    north_rad: float  #: RMS of xi (half the variance)
    east_rad: float  #: RMS of eta (half the variance)
    total_rad: float  #: RMS of the deflection magnitude, sqrt(xi^2 + eta^2)
    per_degree_rad2: np.ndarray  #: deflection variance of each degree n = 0 .. degree_truth (rad^2)


def omitted_deflection_rms_rad(field: GravityField | str, degree_filter: int, degree_truth: int | None = None,
                               r_m: float | None = None, g_mps2: float | None = None,
                               law: "DegreeVarianceLaw | None" = None,
                               law_degree_max: int | None = None) -> OmittedDeflection:
    """Global RMS deflection of the vertical that a field truncated at ``degree_filter`` omits.

    ``theta^2 = (GM/(r^2 g))^2 sum_{n=L_f+1..L_t} (R/r)^(2n) n(n+1) sigma_n^2`` (module
    docstring), split evenly between north and east.

    Parameters
    ----------
    field : GravityField or key
        The truth field (its coefficients ``L_f+1 .. L_t`` are the omitted part;
        a field from :func:`field_with_tail` includes its realized tail).
    degree_filter : int
        The filter's degree ``L_f``.
    degree_truth : int, optional
        ``L_t``, default ``field.n_max``.
    r_m : float, optional
        Radius of evaluation, default ``field.r_ref_m`` (the surface, to within
        the ellipsoid's departure from the reference sphere).
    g_mps2 : float, optional
        Gravity that divides the horizontal disturbance, default ``GM / r^2``
        (the centrifugal term changes it by 0.5 % on Mars).
    law, law_degree_max : optional
        Add the *expected* power of a fitted :class:`DegreeVarianceLaw` for the
        degrees ``L_t+1 .. law_degree_max`` (an un-realized synthetic tail).

    Returns
    -------
    OmittedDeflection
        ``north_rad``, ``east_rad``, ``total_rad`` and the per-degree variances.
    """
    fld = field if isinstance(field, GravityField) else load_field(field)
    lt = fld.n_max if degree_truth is None else int(degree_truth)
    lf = int(degree_filter)
    if not 0 <= lf <= lt <= fld.n_max:
        raise SainsInputError("degree_filter", degree_filter,
                              f"need 0 <= degree_filter <= degree_truth <= {fld.n_max}")
    r = fld.r_ref_m if r_m is None else float(r_m)
    if not r > 0.5 * fld.r_ref_m:
        raise SainsInputError("r_m", r_m, f"allowed range is ({0.5 * fld.r_ref_m:g}, inf)")
    scale = 1.0 if g_mps2 is None else fld.gm_m3ps2 / (r * r) / float(g_mps2)
    top = lt if law is None else max(lt, int(law_degree_max if law_degree_max is not None else lt))
    n = np.arange(top + 1, dtype=float)
    power = np.zeros(top + 1)
    power[: lt + 1] = degree_variance(fld)[: lt + 1]
    if law is not None and top > lt:
        power[lt + 1:] = law(n[lt + 1:])
    per = scale**2 * (fld.r_ref_m / r) ** (2.0 * n) * n * (n + 1.0) * power
    per[: lf + 1] = 0.0
    total2 = float(per.sum())
    return OmittedDeflection(math.sqrt(0.5 * total2), math.sqrt(0.5 * total2), math.sqrt(total2), per)


def auto_deflection_sigma_rad(truth_field: GravityField | str, degree_filter: int,
                              r_m: float | None = None) -> float:
    """The filter's "auto" prior sigma (rad) of each of its two deflection states (north, east).

    ``omitted_deflection_rms_rad(truth_field, degree_filter).north_rad``: the
    global RMS per component of what the filter's degree omits from the
    truth field (its full degree, a synthetic tail included if the truth
    field is one from :func:`field_with_tail`).  A global figure: locally
    the omitted deflection ranges from ~0.3x (0N 0E) to ~6x (Tharsis) of it
    for GMM-3 at degree 5.
    """
    return omitted_deflection_rms_rad(truth_field, degree_filter, r_m=r_m).north_rad


@dataclass(frozen=True)
class DegreeVarianceLaw:
    """``sigma_n^2 = k * n**(-beta)`` (dimensionless degree variance), fitted to a field's degrees."""

    k: float
    beta: float
    n_fit_min: int
    n_fit_max: int
    source: str  #: which field and window it was fitted to

    def __call__(self, n) -> np.ndarray | float:
        out = self.k * np.asarray(n, dtype=float) ** (-self.beta)
        return float(out) if out.ndim == 0 else out


def fit_degree_variance_law(field: GravityField | str, n_fit_min: int | None = None,
                            n_fit_max: int | None = None, *, key_or_path: str | Path | None = None,
                            n_fit: int = DEFAULT_FIT_DEGREES,
                            signal_to_error: float = DEFAULT_SIGNAL_TO_ERROR) -> DegreeVarianceLaw:
    """Fit ``log sigma_n^2 = log K - beta log n`` over the signal-dominated upper degrees.

    Parameters
    ----------
    field : GravityField or key
        Loaded at the file's full degree.
    n_fit_min, n_fit_max : int, optional
        The window.  Default: ``n_fit_max`` = the highest degree whose signal
        power is >= ``signal_to_error`` x the error power of the file's
        uncertainties, ``n_fit_min = n_fit_max - n_fit + 1``.  Required for
        files without uncertainties.
    key_or_path : optional
        Where to read the uncertainties, default the field's key (built-in fields).
    """
    fld = field if isinstance(field, GravityField) else load_field(field)
    sig = degree_variance(fld)
    if n_fit_max is None:
        src = key_or_path if key_or_path is not None else (fld.name if fld.name in FIELD_KEYS else None)
        err = error_degree_variance(src) if src is not None else None
        if err is None:
            raise SainsInputError("n_fit_max", None, f"{fld.name} has no coefficient uncertainties: "
                                  "give the fit window n_fit_min, n_fit_max")
        top = min(len(err), len(sig)) - 1
        nn = np.arange(top + 1)
        good = (nn >= 2) & (sig[: top + 1] >= signal_to_error * err[: top + 1])
        if not np.any(good):
            raise SainsInputError("signal_to_error", signal_to_error, "no degree of the file qualifies")
        n_fit_max = int(nn[good].max())
    n_fit_max = int(n_fit_max)
    n_fit_min = max(2, n_fit_max - int(n_fit) + 1) if n_fit_min is None else int(n_fit_min)
    if not 2 <= n_fit_min < n_fit_max <= fld.n_max:
        raise SainsInputError("fit window", (n_fit_min, n_fit_max), f"need 2 <= min < max <= {fld.n_max}")
    n = np.arange(n_fit_min, n_fit_max + 1, dtype=float)
    slope, intercept = np.polyfit(np.log(n), np.log(sig[n_fit_min: n_fit_max + 1]), 1)
    return DegreeVarianceLaw(float(math.exp(intercept)), float(-slope), n_fit_min, n_fit_max,
                             f"{fld.name} degrees {n_fit_min}-{n_fit_max}")


def law_deflection_rms_rad(law: DegreeVarianceLaw, n_min: int, n_max: int | float = math.inf,
                           r_over_rref: float = 1.0) -> float:
    """Expected RMS deflection magnitude (rad) of the law's degrees ``n_min .. n_max`` at ``r = R_ref r_over_rref``.

    ``sqrt(sum_n (R/r)^(2n) n (n+1) law(n))`` (``g = GM/r^2``).  For
    ``n_max = inf`` (needs ``beta > 3`` and ``r >= R``) the sum is taken to
    degree 10^5 and the remainder added as the integral
    ``K N^(3-beta) / (beta-3)`` of ``n (n+1) K n^-beta ~ K n^(2-beta)``
    from ``N = 10^5 + 1/2``.
    """
    n_min = int(n_min)
    top = 100_000 if math.isinf(n_max) else int(n_max)
    if top < n_min:
        return 0.0
    if math.isinf(n_max) and (law.beta <= 3.0 or r_over_rref < 1.0):
        raise SainsInputError("n_max", n_max, "the law's deflection variance diverges (beta <= 3 or r < R_ref)")
    n = np.arange(n_min, top + 1, dtype=float)
    terms = np.exp(-2.0 * n * math.log(r_over_rref)) * n * (n + 1.0) * law(n)
    total = float(terms.sum())
    if math.isinf(n_max) and r_over_rref == 1.0:
        total += law.k * (top + 0.5) ** (3.0 - law.beta) / (law.beta - 3.0)
    return math.sqrt(total)


def tail_degree_for_fraction(law: DegreeVarianceLaw, n_start: int, fraction: float) -> int:
    """Degree L at which the law's degrees ``n_start .. L`` carry ``fraction`` of the deflection variance beyond ``n_start``.

    Continuous approximation at ``r = R_ref``: the variance beyond N is
    ``~ K N^(3-beta)/(beta-3)``, so the share up to L is
    ``1 - (L/n_start)^(3-beta)`` and ``L = n_start (1-fraction)^(-1/(beta-3))``.
    Needs ``beta > 3`` (otherwise the variance diverges and no share is defined).
    """
    if not 0.0 < fraction < 1.0:
        raise SainsInputError("fraction", fraction, "allowed range is (0, 1)")
    if law.beta <= 3.0:
        raise SainsInputError("law.beta", law.beta, "need beta > 3 for a finite deflection variance")
    return int(math.ceil(n_start * (1.0 - fraction) ** (-1.0 / (law.beta - 3.0))))


class TailCoefficients(NamedTuple):
    """Synthetic coefficients of degrees ``degree_min .. degree_max`` (zero below), with their provenance."""

    C: np.ndarray  #: (degree_max+1, degree_max+1), fully normalized
    S: np.ndarray
    degree_min: int
    degree_max: int
    law: DegreeVarianceLaw
    seed: int | None


def make_tail(field: GravityField | str, degree_max: int = DEFAULT_TAIL_DEGREE, seed: int | None = 0,
              law: DegreeVarianceLaw | None = None) -> TailCoefficients:
    """Seeded random coefficients for degrees ``field.n_max+1 .. degree_max`` following ``law``.

    ``C_nm, S_nm ~ N(0, law(n)/(2n+1))`` independent, ``S_n0 = 0``; drawn
    degree by degree, C then S, orders ascending, from
    ``numpy.random.default_rng(seed)``, so the same seed gives the same tail.

    Parameters
    ----------
    field : GravityField or key
        The file's field (its ``n_max`` is where the tail starts).
    degree_max : int
        Last degree of the tail (default :data:`DEFAULT_TAIL_DEGREE`).
    seed : int or numpy.random.Generator
        Recorded in the result (None for a Generator).
    law : DegreeVarianceLaw, optional
        Default :func:`fit_degree_variance_law` of the field.
    """
    fld = field if isinstance(field, GravityField) else load_field(field)
    degree_max = int(degree_max)
    if degree_max <= fld.n_max:
        raise SainsInputError("degree_max", degree_max, f"must exceed the field's degree {fld.n_max}")
    law = fit_degree_variance_law(fld) if law is None else law
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    C = np.zeros((degree_max + 1, degree_max + 1))
    S = np.zeros((degree_max + 1, degree_max + 1))
    for n in range(fld.n_max + 1, degree_max + 1):
        sd = math.sqrt(law(n) / (2 * n + 1))
        C[n, : n + 1] = sd * rng.standard_normal(n + 1)
        S[n, 1: n + 1] = sd * rng.standard_normal(n)
    C.setflags(write=False)
    S.setflags(write=False)
    return TailCoefficients(C, S, fld.n_max + 1, degree_max, law,
                            None if isinstance(seed, np.random.Generator) else seed)


def field_with_tail(field: GravityField | str, tail: TailCoefficients) -> GravityField:
    """The file's field extended by a synthetic tail, as a :class:`GravityField` of degree ``tail.degree_max``.

    The file's coefficients are kept unchanged to ``field.n_max``; the tail
    supplies the rest.  Same GM, R_ref and frame (a lunar PA tail is rotated
    to ME with the file's coefficients).  Use it as any field:
    ``GravityModel(body, field_with_tail(f, make_tail(f, 360, seed)))``.
    """
    fld = field if isinstance(field, GravityField) else load_field(field)
    if tail.degree_min != fld.n_max + 1:
        raise SainsInputError("tail", tail.degree_min, f"must start at degree {fld.n_max + 1}")
    L = tail.degree_max
    C = np.array(tail.C, dtype=float)
    S = np.array(tail.S, dtype=float)
    C[: fld.n_max + 1, : fld.n_max + 1] = fld.C
    S[: fld.n_max + 1, : fld.n_max + 1] = fld.S
    C.setflags(write=False)
    S.setflags(write=False)
    seed = "generator" if tail.seed is None else tail.seed
    return replace(fld, name=f"{fld.name}+tail{L}", n_max=L, C=C, S=S,
                   source=(f"{fld.source}; synthetic tail degrees {tail.degree_min}-{L}, "
                           f"sigma_n^2 = {tail.law.k:.4g} n^-{tail.law.beta:.4g} ({tail.law.source}), "
                           f"seed {seed}"))


def quadrature_omitted_deflection_rms_arcsec(body, key, lf: int, lt: int) -> tuple[float, float]:
    """RMS over the sphere r = R_ref of (deflection at lt - deflection at lf), north and east (arcsec).

    The direct method, beside the closed form of :func:`omitted_deflection_rms_rad`: a
    Gauss-Legendre x uniform-longitude quadrature, exact for the degrees involved, of the
    deflections that :class:`~sains.gravity.GravityModel` computes at the two degrees (slow:
    O(lt^2) evaluations).
    """
    from .geodesy import pf_to_geodetic
    from .gravity import GravityModel

    fld = load_field(key)
    nlat, nlon = lt + 1, 2 * lt + 2
    x, w = np.polynomial.legendre.leggauss(nlat)
    mt, mf = GravityModel(body, fld, lt), GravityModel(body, fld, lf)
    sn = se = 0.0
    for t, wt in zip(x, w):
        u = math.sqrt(1.0 - t * t)
        for k in range(nlon):
            lam = 2.0 * math.pi * k / nlon
            lat, lon, h = pf_to_geodetic(body, fld.r_ref_m * np.array([u * math.cos(lam), u * math.sin(lam), t]))
            a, b = mt.deflection(lat, lon, h), mf.deflection(lat, lon, h)
            sn += wt * (a[0] - b[0]) ** 2
            se += wt * (a[1] - b[1]) ** 2
    norm = 2.0 * nlon  # the Gauss-Legendre weights sum to 2, times nlon longitudes
    return math.sqrt(sn / norm), math.sqrt(se / norm)
