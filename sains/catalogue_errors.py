"""Catalogue errors for the simulated world: each star's own Hipparcos 2 errors, fixed per run (issue 9).

The truth world and the filter have shared the same catalogue, so the
catalogue's own errors never appeared.  Here each star's astrometry is
perturbed once per run by Gaussian errors with its formal standard errors
(:func:`sains.almanac.load_catalogue_errors`, van Leeuwen 2007)::

    d_alpha* ~ N(0, sigma_ra*),  d_delta ~ N(0, sigma_dec),  d_parallax ~ N(0, sigma_plx),
    d_mu_alpha* ~ N(0, sigma_pmra*),  d_mu_delta ~ N(0, sigma_pmdec)

(independent; the catalogue's correlations are not used), plus optionally a
systematic rotation of the whole frame: a small orientation ``eps`` (rad,
ICRF components) and spin ``omega`` (rad/yr), whose effect on a star at
``u`` is ``d_u = eps x u`` and ``d_mu = omega x u``, resolved on the local
east and north unit vectors ``e = (-sin a, cos a, 0)``,
``n = (-sin d cos a, -sin d sin a, cos d)``.  The Hipparcos frame is aligned
to the ICRS to 0.6 mas per axis at J1991.25 and non-rotating to 0.25 mas/yr
per axis (Kovalevsky et al. 1997, A&A 323, 620); van Leeuwen 2007 (A&A 474,
653) keeps that alignment.

The position error propagated to an epoch ``Delta t`` years from J1991.25
is, per component (the linear space motion of :mod:`sains.almanac`)::

    d_pos(t) = d_pos + Delta t d_mu,   sigma(t)^2 = sigma_pos^2 + (Delta t sigma_pm)^2

(:func:`propagated_position_sigma_mas`; the neglected correlation between
position and proper motion is small at the Hipparcos epoch, which was chosen
to minimise it).  Give the perturbed catalogue to the truth world's
:class:`sains.almanac.Almanac`; the filter keeps the published one.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .almanac import HIP2_EPOCH_JD_TT, Catalogue, CatalogueErrors
from .constants import JULIAN_YEAR_S, MAS, SECONDS_PER_DAY
from .errors import SainsInputError

__all__ = ["CatalogueDraw", "draw_catalogue_errors", "perturb_catalogue", "propagated_position_sigma_mas",
           "years_from_catalogue_epoch", "HIPPARCOS_FRAME_ROTATION_SIGMA_MAS",
           "HIPPARCOS_FRAME_SPIN_SIGMA_MAS_PER_YR"]

HIPPARCOS_FRAME_ROTATION_SIGMA_MAS = 0.6  # per axis at J1991.25, Kovalevsky et al. 1997, A&A 323, 620
HIPPARCOS_FRAME_SPIN_SIGMA_MAS_PER_YR = 0.25  # per axis, Kovalevsky et al. 1997, A&A 323, 620


class CatalogueDraw(NamedTuple):
    """One run's catalogue errors (added to the published values), mas and mas/yr, per star."""

    hip: np.ndarray
    d_ra_star_mas: np.ndarray  #: error of alpha* = alpha cos(dec), star's own part + frame rotation
    d_dec_mas: np.ndarray
    d_parallax_mas: np.ndarray
    d_pmra_mas_per_yr: np.ndarray  #: error of mu_alpha*, star's own part + frame spin
    d_pmdec_mas_per_yr: np.ndarray
    frame_rotation_rad: np.ndarray  #: (3,) ICRF orientation error eps
    frame_spin_rad_per_yr: np.ndarray  #: (3,) ICRF spin omega
    seed: int | None


def _east_north(ra: np.ndarray, dec: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    ca, sa, cd, sd = np.cos(ra), np.sin(ra), np.cos(dec), np.sin(dec)
    u = np.stack([cd * ca, cd * sa, sd], axis=-1)
    e = np.stack([-sa, ca, np.zeros_like(ra)], axis=-1)
    n = np.stack([-sd * ca, -sd * sa, cd], axis=-1)
    return u, e, n


def _vector3(name: str, v) -> np.ndarray:
    a = np.zeros(3) if v is None else np.asarray(v, dtype=float)
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise SainsInputError(name, v, "must be three finite numbers")
    return a


def draw_catalogue_errors(cat: Catalogue, errors: CatalogueErrors, seed: int | np.random.Generator | None = 0, *,
                          star_errors: bool = True, frame_rotation_sigma_mas: float = 0.0,
                          frame_spin_sigma_mas_per_yr: float = 0.0, frame_rotation_rad=None,
                          frame_spin_rad_per_yr=None) -> CatalogueDraw:
    """Draw one run's catalogue errors for the stars of ``cat``.

    Parameters
    ----------
    cat : Catalogue
        Any subset of Hipparcos 2 (e.g. ``load_catalogue(6.0)``).
    errors : CatalogueErrors
        From :func:`sains.almanac.load_catalogue_errors` (aligned here by HIP).
    seed : int or numpy.random.Generator
        ``numpy.random.default_rng(seed)``; draws are, in order: the five
        per-star columns (each ``len(cat)`` normals), then the frame
        rotation (3) and spin (3) normals, so the same seed gives the same
        errors.
    star_errors : bool
        False: only the systematic part.
    frame_rotation_sigma_mas, frame_spin_sigma_mas_per_yr : float
        Per-axis sigma of a random frame orientation / spin (0: none; the
        Hipparcos values are :data:`HIPPARCOS_FRAME_ROTATION_SIGMA_MAS`,
        :data:`HIPPARCOS_FRAME_SPIN_SIGMA_MAS_PER_YR`).
    frame_rotation_rad, frame_spin_rad_per_yr : (3,), optional
        A given systematic rotation (rad) / spin (rad/yr) added to the random one.
    """
    err = errors.for_catalogue(cat)
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    n = len(cat)
    cols = []
    for f in ("sigma_ra_star_mas", "sigma_dec_mas", "sigma_parallax_mas", "sigma_pmra_mas_per_yr",
              "sigma_pmdec_mas_per_yr"):
        z = rng.standard_normal(n)
        cols.append(z * getattr(err, f) if star_errors else np.zeros(n))
    eps = rng.standard_normal(3) * float(frame_rotation_sigma_mas) * MAS + _vector3("frame_rotation_rad",
                                                                                    frame_rotation_rad)
    omg = rng.standard_normal(3) * float(frame_spin_sigma_mas_per_yr) * MAS + _vector3("frame_spin_rad_per_yr",
                                                                                      frame_spin_rad_per_yr)
    u, e, nn = _east_north(np.asarray(cat.ra_rad), np.asarray(cat.dec_rad))
    du = np.cross(eps, u)
    dmu = np.cross(omg, u)
    cols[0] = cols[0] + np.einsum("ij,ij->i", e, du) / MAS
    cols[1] = cols[1] + np.einsum("ij,ij->i", nn, du) / MAS
    cols[3] = cols[3] + np.einsum("ij,ij->i", e, dmu) / MAS
    cols[4] = cols[4] + np.einsum("ij,ij->i", nn, dmu) / MAS
    return CatalogueDraw(np.asarray(cat.hip).copy(), *cols, eps, omg,
                         None if isinstance(seed, np.random.Generator) else seed)


def perturb_catalogue(cat: Catalogue, draw: CatalogueDraw) -> Catalogue:
    """The catalogue with one run's errors added (for the truth world's Almanac).

    ``ra += d_alpha* / cos(dec)`` (rad), ``dec += d_delta``, the parallax and
    proper motions by their errors; magnitudes unchanged.  A parallax pushed
    to <= 0 is handled by the almanac as a very distant star (1 Gpc).
    """
    if len(draw.hip) != len(cat) or np.any(draw.hip != cat.hip):
        raise SainsInputError("draw", "hip", "was drawn for another catalogue (HIP numbers differ)")
    dec = np.asarray(cat.dec_rad)
    cosd = np.cos(dec)
    new_dec = dec + draw.d_dec_mas * MAS
    new_ra = np.mod(np.asarray(cat.ra_rad) + draw.d_ra_star_mas * MAS / cosd, 2.0 * np.pi)
    return Catalogue(cat.hip, new_ra, new_dec, cat.parallax_mas + draw.d_parallax_mas,
                     cat.pmra_mas_per_yr + draw.d_pmra_mas_per_yr, cat.pmdec_mas_per_yr + draw.d_pmdec_mas_per_yr,
                     cat.hp_mag, cat.b_v_mag,
                     source=f"{cat.source} perturbed by its standard errors (seed {draw.seed})",
                     mag_max=cat.mag_max, epoch_jd_tt=cat.epoch_jd_tt)


def years_from_catalogue_epoch(t_tdb_s: float, epoch_jd_tt: float = HIP2_EPOCH_JD_TT) -> float:
    """Julian years from the catalogue epoch (J1991.25) to ``t_tdb_s`` (TDB s past J2000; TT-TDB ignored)."""
    return (t_tdb_s / SECONDS_PER_DAY - (epoch_jd_tt - 2451545.0)) * SECONDS_PER_DAY / JULIAN_YEAR_S


def propagated_position_sigma_mas(errors: CatalogueErrors, dt_yr: float) -> tuple[np.ndarray, np.ndarray]:
    """``(sigma_ra*, sigma_dec)`` (mas) at ``dt_yr`` years from the catalogue epoch.

    ``sigma(t)^2 = sigma_pos^2 + (dt sigma_pm)^2`` per component (module
    docstring); the frame rotation and spin, if drawn, add
    ``sigma_rot^2 + (dt sigma_spin)^2`` times a direction-dependent factor
    (not included here).
    """
    dt = float(dt_yr)
    return (np.hypot(errors.sigma_ra_star_mas, dt * errors.sigma_pmra_mas_per_yr),
            np.hypot(errors.sigma_dec_mas, dt * errors.sigma_pmdec_mas_per_yr))
