"""Reference-ellipsoid geometry and the locally level frame.

Equations (13), (14), (15), (18) and (19) of the SAINS paper (Malay, Gaylor
and Davis), written for any :class:`~sains.bodies.Body`.  Latitude is
planetodetic, longitude east; the locally level frame ``l`` is
east-north-up.
"""

from __future__ import annotations

import math

import numpy as np

from .attitude import as_floats
from .bodies import Body

__all__ = [
    "radii_of_curvature", "position_rate", "omega_im_l", "omega_ml_l", "r_l",
    "geodetic_to_pf", "pf_to_geodetic", "mat_lm", "azimuth_elevation", "skew", "cross3", "mat3_rows", "cross_rows",
    "dot3_rows",
]


def cross3(a, b) -> np.ndarray:
    """Cross product of two 3-vectors (a fast ``np.cross`` for the hot paths)."""
    a0, a1, a2 = as_floats(a)
    b0, b1, b2 = as_floats(b)
    return np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])


def dot3_rows(a: np.ndarray, b) -> np.ndarray:
    """Row-wise dot products over the last axis (3) in one order, ``(a0 b0 + a1 b1) + a2 b2``: the order
    of the compiled kernels' ``dot3`` (sains/native/vec3.h); numpy's ``vecdot``, ``einsum`` and ``@``
    leave theirs to BLAS."""
    return (a[..., 0] * b[..., 0] + a[..., 1] * b[..., 1]) + a[..., 2] * b[..., 2]


def mat3_rows(m: np.ndarray, x: np.ndarray) -> np.ndarray:
    """``x @ m.T`` for n x 3 rows ``x`` (``m @ x[j]`` for each row), written out as sums of columns: the
    same arithmetic for one row as for many (a matrix product's order of summation depends on its
    shape), so that n intervals computed at once equal n computed one at a time, bit for bit."""
    (a, b, c), (d, e, f), (g, h, i) = np.asarray(m, dtype=float).tolist()
    x0, x1, x2 = x[:, 0], x[:, 1], x[:, 2]
    out = np.empty((len(x), 3))
    out[:, 0] = (a * x0 + b * x1) + c * x2
    out[:, 1] = (d * x0 + e * x1) + f * x2
    out[:, 2] = (g * x0 + h * x1) + i * x2
    return out


def cross_rows(a, b) -> np.ndarray:
    """:func:`cross3` of each row of ``a`` with each row of ``b`` (n x 3 each, or one 3-vector either): the
    arithmetic of ``np.cross`` (products, then their difference), so the same bits, without its
    ~10 us of set-up per call."""
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    out[..., 0] = a1 * b2 - a2 * b1
    out[..., 1] = a2 * b0 - a0 * b2
    out[..., 2] = a0 * b1 - a1 * b0
    return out


def skew(v: np.ndarray) -> np.ndarray:
    """Cross-product matrix: ``skew(a) @ b == cross(a, b)`` (the paper's F, eq. 17)."""
    v0, v1, v2 = as_floats(v)
    return np.array([[0.0, -v2, v1], [v2, 0.0, -v0], [-v1, v0, 0.0]])


def radii_of_curvature(body: Body, lat_rad):
    """Meridian and prime-vertical radii ``(R_m, R_p)``, paper eq. (14).

    ``R_m = a (1 - e^2) / (1 - e^2 sin^2 phi)^(3/2)``,
    ``R_p = a / (1 - e^2 sin^2 phi)^(1/2)``.
    """
    e2 = body.e2
    if type(lat_rad) is float:  # one point: the same arithmetic in floats (math gives numpy's results)
        w2 = 1.0 - e2 * math.sin(lat_rad) ** 2
        return body.a_m * (1.0 - e2) / (w2 * math.sqrt(w2)), body.a_m / math.sqrt(w2)
    w2 = 1.0 - e2 * np.sin(lat_rad) ** 2
    r_p = body.a_m / np.sqrt(w2)
    r_m = body.a_m * (1.0 - e2) / (w2 * np.sqrt(w2))
    return r_m, r_p


def position_rate(body: Body, lat_rad: float, h_m: float, v_l_mps: np.ndarray) -> np.ndarray:
    """``[dphi/dt, dlambda/dt, dh/dt]`` from the ENU velocity, paper eq. (13)."""
    r_m, r_p = radii_of_curvature(body, lat_rad)
    ve, vn, vu = v_l_mps
    return np.array([vn / (r_m + h_m), ve / ((r_p + h_m) * np.cos(lat_rad)), vu])


def omega_im_l(body: Body, lat_rad: float) -> np.ndarray:
    """Planet rotation rate resolved in ENU, ``[0, w cos phi, w sin phi]``, paper eq. (18)."""
    w = body.omega_radps
    return np.array([0.0, w * np.cos(lat_rad), w * np.sin(lat_rad)])


def omega_ml_l(body: Body, lat_rad: float, h_m: float, v_l_mps: np.ndarray) -> np.ndarray:
    """Transport rate of the ENU frame over the planet, paper eq. (18)."""
    r_m, r_p = radii_of_curvature(body, lat_rad)
    ve, vn, _ = v_l_mps
    return np.array([-vn / (r_m + h_m), ve / (r_p + h_m), ve * np.tan(lat_rad) / (r_p + h_m)])


def r_l(body: Body, lat_rad: float, h_m: float) -> np.ndarray:
    """Position from the body's centre resolved in ENU, paper eq. (19)."""
    e2 = body.e2
    s, c = np.sin(lat_rad), np.cos(lat_rad)
    w = np.sqrt(1.0 - e2 * s * s)
    return np.array([0.0, -body.a_m * e2 * c * s / w, body.a_m * w + h_m])


def geodetic_to_pf(body: Body, lat_rad, lon_rad, h_m) -> np.ndarray:
    """Planet-fixed Cartesian position (m) of a planetodetic point."""
    if type(lat_rad) is float and type(lon_rad) is float and type(h_m) is float:
        # one point (the truth's and the gravity cache's hot path): the same arithmetic in floats
        # (math.sin/cos/sqrt give numpy's float64 results bit for bit), without np.stack
        e2 = body.e2
        sl = math.sin(lat_rad)
        r_p = body.a_m / math.sqrt(1.0 - e2 * sl ** 2)
        c = math.cos(lat_rad)
        return np.array([(r_p + h_m) * c * math.cos(lon_rad), (r_p + h_m) * c * math.sin(lon_rad),
                         (r_p * (1.0 - e2) + h_m) * sl])
    _, r_p = radii_of_curvature(body, lat_rad)
    c = np.cos(lat_rad)
    return np.stack([
        (r_p + h_m) * c * np.cos(lon_rad),
        (r_p + h_m) * c * np.sin(lon_rad),
        (r_p * (1.0 - body.e2) + h_m) * np.sin(lat_rad),
    ], axis=-1)


def pf_to_geodetic(body: Body, r_m: np.ndarray) -> tuple[float, float, float]:
    """Planetodetic ``(lat_rad, lon_rad, h_m)`` of a planet-fixed position.

    Newton iteration on latitude (converges to 1e-15 rad in 3-4 steps for any
    point outside a few km of the centre).
    """
    x, y, z = np.asarray(r_m, dtype=float)
    lon = np.arctan2(y, x)
    p = np.hypot(x, y)
    e2 = body.e2
    lat = np.arctan2(z, p * (1.0 - e2))
    for _ in range(6):
        _, r_p = radii_of_curvature(body, lat)
        lat_new = np.arctan2(z + e2 * r_p * np.sin(lat), p)
        if abs(lat_new - lat) < 1e-15:
            lat = lat_new
            break
        lat = lat_new
    _, r_p = radii_of_curvature(body, lat)
    s, c = np.sin(lat), np.cos(lat)
    h = p * c + z * s - body.a_m * np.sqrt(1.0 - e2 * s * s)
    return float(lat), float(lon), float(h)


def mat_lm(lat_rad: float, lon_rad: float) -> np.ndarray:
    """Planet-fixed to east-north-up at (lat, lon): rows are e, n, u in m."""
    sl, cl = math.sin(lat_rad), math.cos(lat_rad)
    so, co = math.sin(lon_rad), math.cos(lon_rad)
    return np.array([
        [-so, co, 0.0],
        [-sl * co, -sl * so, cl],
        [cl * co, cl * so, sl],
    ])


def azimuth_elevation(s_l: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Azimuth (from north through east) and elevation, radians, of ENU unit vectors."""
    s_l = np.asarray(s_l, dtype=float)
    az = np.arctan2(s_l[..., 0], s_l[..., 1]) % (2.0 * np.pi)
    el = np.arcsin(np.clip(s_l[..., 2], -1.0, 1.0))
    return az, el
