"""Differences between rotation models of a body (issue 9): the truth world's orientation vs the filter's.

Rotation-model difference
=========================
Two PCK rotation models ``a`` and ``b`` (e.g. IAU 2000 = pck00008 and
IAU 2015 = pck00011 for Mars) give ``mat_mj_a(t)`` and ``mat_mj_b(t)``.  The
rotation from frame ``m_a`` to frame ``m_b``::

    mat_ab = mat_mj_a @ mat_mj_b.T   (maps m_b components to m_a components)

is a small rotation; its rotation vector ``phi`` (rad, components in
``m_a``, equal to those in ``m_b`` to second order), defined by
``mat_ab = exp([phi x])`` (Rodrigues, active: the b axes are the a axes
turned by phi), is what :func:`rotation_difference_m` returns.  To first
order ``x_b = x_a - phi x x_a`` for the components of one inertial vector
(a star direction), and a site with the same planet-fixed coordinates
``r`` in both models sits, seen in ``m_a``, at ``mat_ab r = r + phi x r``:
:func:`site_displacement_l` gives that displacement in east-north-up
(metres).  ``mat_lm @ phi`` (:func:`rotation_difference_l`) splits phi at a
site into a horizontal tilt (east, north; equivalent to a position error
``phi_north`` <-> east displacement etc.) and a rotation about the vertical
(an azimuth error).

Measured (tests/test_orientation.py, checked against SPICE ``pxform`` with
each kernel): Mars IAU 2000 vs IAU 2015 ``|phi|`` = 10.8" on 2030-01-01.

The Moon: IAU_MOON vs the DE421 mean-Earth frame
================================================
sains' lunar frame ``m`` is IAU_MOON; the lunar fields are rotated from
DE421 PA to DE421 ME (sains.gravity).  The offset between IAU_MOON and the
true DE421 ME orientation needs the DE421 lunar libration angles (NAIF
binary PCK ``moon_pa_de421_1900-2050.bpc``).  They are not in the data here:
the ``de421.bsp`` of skyfield-data 7.0 (the only ephemeris installed) has
the 15 planetary segments and no libration segment (checked with
``jplephem.spk.SPK.open``), shared/data has no lunar binary PCK, and no
copy was found in the indexed public repositories.  So the offset is not
measured here; its bound is NAIF's statement in moon_080317.tf: IAU_MOON
differs from MOON_ME_DE421 by 0.0025 deg on average and 0.0051 deg
(18.4") at most, i.e. 76 m / 155 m on the surface
(:data:`IAU_MOON_VS_ME_DE421_MAX_RAD`).  At the site this acts like
:func:`site_displacement_l` of a rotation of that size.  Implementing the
better orientation requires that kernel (read with spiceypy or jplephem's
``PCK``) and is left open.
"""

from __future__ import annotations

import math

import numpy as np

from .bodies import Body
from .constants import ARCSEC, DEG
from .errors import SainsInputError
from .geodesy import geodetic_to_pf, mat_lm
from .rotation import RotationModel

__all__ = ["rotation_vector", "rotation_difference_m", "rotation_difference_l", "site_displacement_l",
           "IAU_MOON_VS_ME_DE421_MAX_RAD", "IAU_MOON_VS_ME_DE421_MEAN_RAD"]

IAU_MOON_VS_ME_DE421_MAX_RAD = 0.0051 * DEG  # peak, NAIF moon_080317.tf (IAU_MOON vs MOON_ME_DE421, 18.4")
IAU_MOON_VS_ME_DE421_MEAN_RAD = 0.0025 * DEG  # average, NAIF moon_080317.tf (9.0")


def rotation_vector(mat: np.ndarray) -> np.ndarray:
    """Rotation vector ``phi`` (rad) of a rotation matrix, ``mat = exp([phi x])`` (active, Rodrigues).

    ``|phi| = atan2(|v|, (trace - 1)/2)`` with ``v = (m32 - m23, m13 - m31,
    m21 - m12)/2 = sin|phi| phi/|phi|``; accurate for small angles (no
    ``acos`` near 1) and valid to |phi| < pi.
    """
    m = np.asarray(mat, dtype=float)
    if m.shape != (3, 3) or not np.all(np.isfinite(m)):
        raise SainsInputError("mat", mat, "must be a finite 3x3 rotation matrix")
    v = 0.5 * np.array([m[2, 1] - m[1, 2], m[0, 2] - m[2, 0], m[1, 0] - m[0, 1]])
    s = float(np.linalg.norm(v))
    c = 0.5 * (float(np.trace(m)) - 1.0)
    angle = math.atan2(s, c)
    if s == 0.0:
        return np.zeros(3)
    return v * (angle / s)


def rotation_difference_m(model_a: RotationModel | Body, model_b: RotationModel | Body,
                          t_tdb_s: float) -> np.ndarray:
    """Rotation vector (rad, planet-fixed components) from model a's frame to model b's at ``t_tdb_s``.

    ``phi`` with ``mat_mj_a @ mat_mj_b.T = exp([phi x])`` (module docstring):
    the b axes are the a axes turned by ``phi``.  Accepts
    :class:`~sains.rotation.RotationModel` or :class:`~sains.bodies.Body`.
    """
    ra = model_a.rotation if isinstance(model_a, Body) else model_a
    rb = model_b.rotation if isinstance(model_b, Body) else model_b
    if ra.body_id != rb.body_id:
        raise SainsInputError("model_b", rb.body_id, f"must be a model of the same body ({ra.body_id})")
    return rotation_vector(ra.mat_mj(t_tdb_s) @ rb.mat_mj(t_tdb_s).T)


def rotation_difference_l(phi_m, lat_rad: float, lon_rad: float) -> np.ndarray:
    """``mat_lm @ phi``: the rotation difference at a site, east-north-up (rad).

    East and north components tilt the local frame (like a position error);
    the up component turns it about the vertical (an azimuth error).
    """
    return mat_lm(lat_rad, lon_rad) @ np.asarray(phi_m, dtype=float)


def site_displacement_l(body: Body, phi_m, lat_rad: float, lon_rad: float, h_m: float = 0.0) -> np.ndarray:
    """Apparent displacement (m, east-north-up) of a site between the two models: ``mat_lm (phi x r)``.

    A site with the same planet-fixed coordinates in both models is, in
    inertial space, where model a would put the point ``r + phi x r``.
    """
    r = geodetic_to_pf(body, lat_rad, lon_rad, h_m)
    return mat_lm(lat_rad, lon_rad) @ np.cross(np.asarray(phi_m, dtype=float), r)


