"""Astronomic latitude and longitude: the direction of the plumb line (issue 9).

The astronomic zenith is ``up = -g/|g|`` with ``g`` the gravity (gravitation
+ centrifugal) in the sains planet-fixed frame ``m``.  Its astronomic
latitude is the angle of the plumb line to the equatorial plane and its
astronomic longitude the angle of its meridian plane from the prime
meridian::

    Phi    = asin(up_z) = atan2(up_z, hypot(up_x, up_y))
    Lambda = atan2(up_y, up_x)

The deflection of the vertical relative to the ellipsoid normal at the
planetodetic ``(phi, lambda)`` is, with the definitions and signs of
:func:`sains.gravity.deflection_of_vertical` (Heiskanen & Moritz 1967,
Physical Geodesy, ch. 2 and 5; ``xi`` positive when the zenith is
tilted north of the normal, ``eta`` positive when tilted east)::

    xi  = Phi - phi
    eta = (Lambda - lambda) cos(phi)

so that, exactly (these are definitions, not approximations)::

    Phi = phi + xi,    Lambda = lambda + eta / cos(phi)

To first order ``xi = up_N`` and ``eta = up_E``, the north and east
components of the zenith in east-north-up.  Angles in radians.
"""

from __future__ import annotations

import math

import numpy as np

from .errors import SainsInputError
from .geodesy import mat_lm

__all__ = ["astronomic_lat_lon", "deflection_from_astronomic", "plumb_line_m", "astronomic_from_gravity_m",
           "deflection_from_gravity_m", "zenith_l"]


def _cos_lat(lat):
    c = np.cos(lat)
    if np.any(np.abs(c) < 1e-15):
        raise SainsInputError("lat_rad", lat, "astronomic longitude is undefined at the poles (|lat| = 90 deg)")
    return c


def _out(x):
    x = np.asarray(x, dtype=float)
    return float(x) if x.ndim == 0 else x


def astronomic_lat_lon(lat_rad, lon_rad, xi_rad, eta_rad):
    """Astronomic ``(Phi_rad, Lambda_rad)`` from planetodetic ``(phi, lambda)`` and the deflection.

    ``Phi = phi + xi``, ``Lambda = lambda + eta / cos(phi)`` (module
    docstring; inverse of the definitions of
    :func:`sains.gravity.deflection_of_vertical`).  Scalars or arrays;
    ``Lambda`` is not wrapped.
    """
    lat = np.asarray(lat_rad, dtype=float)
    lon = np.asarray(lon_rad, dtype=float)
    return _out(lat + np.asarray(xi_rad, dtype=float)), _out(lon + np.asarray(eta_rad, dtype=float) / _cos_lat(lat))


def deflection_from_astronomic(lat_rad, lon_rad, Phi_rad, Lambda_rad):
    """``(xi_rad, eta_rad)`` = ``(Phi - phi, (Lambda - lambda) cos(phi))``, the longitude difference wrapped to (-pi, pi]."""
    lat = np.asarray(lat_rad, dtype=float)
    dlon = np.remainder(np.asarray(Lambda_rad, dtype=float) - np.asarray(lon_rad, dtype=float) + math.pi,
                        2.0 * math.pi) - math.pi
    return _out(np.asarray(Phi_rad, dtype=float) - lat), _out(dlon * np.cos(lat))


def plumb_line_m(Phi_rad: float, Lambda_rad: float) -> np.ndarray:
    """Unit zenith (up along the plumb line) in the planet-fixed frame ``m``:
    ``(cos Phi cos Lambda, cos Phi sin Lambda, sin Phi)``."""
    cp = math.cos(Phi_rad)
    return np.array([cp * math.cos(Lambda_rad), cp * math.sin(Lambda_rad), math.sin(Phi_rad)])


def astronomic_from_gravity_m(g_m) -> tuple[float, float]:
    """``(Phi_rad, Lambda_rad)`` of the plumb line of a gravity vector ``g_m`` (m/s^2, frame ``m``, pointing down)."""
    g = np.asarray(g_m, dtype=float)
    norm = float(np.sqrt(g @ g)) if g.shape == (3,) else 0.0
    if not norm > 0.0 or not math.isfinite(norm):
        raise SainsInputError("g_m", g_m, "must be three finite numbers, not all zero (m/s^2)")
    up = -g / norm
    return math.atan2(up[2], math.hypot(up[0], up[1])), math.atan2(up[1], up[0])


def deflection_from_gravity_m(lat_rad: float, lon_rad: float, g_m) -> tuple[float, float]:
    """``(xi_rad, eta_rad)`` of a gravity vector at a planetodetic point (the definitions above)."""
    Phi, Lam = astronomic_from_gravity_m(g_m)
    return deflection_from_astronomic(lat_rad, lon_rad, Phi, Lam)


def zenith_l(lat_rad: float, lon_rad: float, xi_rad: float, eta_rad: float) -> np.ndarray:
    """Unit astronomic zenith in east-north-up at ``(phi, lambda)`` for a deflection ``(xi, eta)`` (exact).

    ``mat_lm(phi, lambda) @ plumb_line_m(phi + xi, lambda + eta / cos phi)``;
    to first order ``(eta, xi, 1)``.
    """
    Phi, Lam = astronomic_lat_lon(lat_rad, lon_rad, xi_rad, eta_rad)
    return mat_lm(lat_rad, lon_rad) @ plumb_line_m(Phi, Lam)
