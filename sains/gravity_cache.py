"""Fast evaluation of an expensive (high-degree) truth gravity model (issue 9).

:class:`CachedGravity` wraps a :class:`sains.gravity.GravityModel` and offers
the same methods the blocks call (``gravitation_l``, ``gravity_l``,
``gravitation_pf``, ``gravity_pf``, ``deflection``, ``describe`` and the
attributes ``body``, ``field``, ``degree``):

* **Stationary vehicle**: the first site is evaluated exactly, and any
  repeated query returns the remembered value: the model is evaluated once per site; the same
  site again (planet-fixed position within 1 um) returns that exact value
  (no interpolation).
* **Moving vehicle**: the model is evaluated only at the nodes of a local
  grid, uniform in planetodetic latitude, longitude and height with a
  spacing of ``max_move_m`` metres (north, east, up) at the latitude where
  the grid was anchored, i.e. it is re-evaluated whenever the vehicle has
  moved more than about ``max_move_m`` from the points already evaluated.
  Between nodes the *residual* ``g_full - g_ref`` in the planet-fixed frame
  ``m`` is interpolated trilinearly, and the reference ``g_ref``, the same
  field to a low degree (default 2, the cheap pure-Python kernel), is added
  back exactly at the query point.  Interpolating the residual in ``m``
  (not east-north-up components) keeps the interpolated quantity smooth:
  its error is ``<= s^2/8 max|d^2 g_res/dx^2|``, about
  ``(n s / R)^2 / 8`` of the residual of degree n, so ~4e-5 of the residual
  for n = 120 and s = 500 m on Mars (measured in tests/test_gravity_cache.py
  and benchmarks/bench_truth_gravity.py).
* Nodes are kept in a dictionary (at most ``max_nodes``; the grid is
  cleared and re-anchored when full, or when the vehicle has gone so far in
  latitude that the east spacing has changed by more than a factor 1.5).
  Within 0.5 deg of a pole the grid is not used and every call is direct.

State is only a cache: results do not depend on the call history except
through which exact site is remembered, and the interpolation error is
bounded as above.
"""

from __future__ import annotations

import math

import numpy as np

from .errors import SainsInputError, check_finite
from .geodesy import geodetic_to_pf, mat_lm, pf_to_geodetic
from .gravity import GravityModel, check_geodetic

__all__ = ["CachedGravity", "DEFAULT_MAX_MOVE_M", "DEFAULT_REFERENCE_DEGREE"]

DEFAULT_MAX_MOVE_M = 500.0  # grid spacing: interpolation error ~1e-5 of the degree-120 residual (see docstring)
DEFAULT_REFERENCE_DEGREE = 2  # evaluated exactly at every query: 18 us (degree 8: 47 us) with the same errors (measured)
_POLE_LAT_RAD = math.radians(89.5)  # beyond this |lat| every call is a direct evaluation
_MAX_EAST_STRETCH = 1.5  # re-anchor when the east spacing has changed by this factor
_SAME_SITE_M = 1e-6  # the same site: gravity changes by < 1e-11 m/s^2 over 1 um (gradient ~2.2e-6 s^-2)


class CachedGravity:
    """A high-degree :class:`~sains.gravity.GravityModel` evaluated once per site or per grid node.

    Parameters
    ----------
    model : GravityModel
        The expensive model (e.g. GMM-3 at 120, LP165P at 165, a field with a
        synthetic tail).  A ``'normal'`` model or one of degree <=
        ``reference_degree`` is passed through unchanged.
    max_move_m : float
        Grid spacing (m), the distance the vehicle may move before the model
        is evaluated again (at new nodes).
    reference_degree : int
        Degree of the exactly evaluated low-degree part.
    max_nodes : int
        Bound on the number of stored grid nodes (memory: 32 bytes each).

    Attributes
    ----------
    n_model_calls : int
        How many times the expensive model has been evaluated (for benchmarks).
    """

    def __init__(self, model: GravityModel, max_move_m: float = DEFAULT_MAX_MOVE_M,
                 reference_degree: int = DEFAULT_REFERENCE_DEGREE, max_nodes: int = 100_000):
        if not isinstance(model, GravityModel):
            raise SainsInputError("model", model, "must be a sains.gravity.GravityModel")
        s = check_finite("max_move_m", max_move_m)
        if not s > 0.0:
            raise SainsInputError("max_move_m", max_move_m, "must be > 0 (metres)")
        if int(max_nodes) < 8:
            raise SainsInputError("max_nodes", max_nodes, "must be >= 8")
        self.model = model
        self.body = model.body
        self.field = model.field
        self.degree = model.degree
        self.max_move_m = float(s)
        self.max_nodes = int(max_nodes)
        self._passthrough = model.field is None or model.degree <= int(reference_degree)
        self.reference = None if self._passthrough else GravityModel(model.body, model.field, int(reference_degree))
        self._w2 = model.body.omega_radps ** 2
        self._site = None  # (r_m, g_m) of the last query
        self._anchor = None  # (lat0, lon0, h0, dlat, dlon, dh)
        self._nodes: dict[tuple[int, int, int], tuple[float, float, float]] = {}
        self.n_model_calls = 0

    # --- internals -------------------------------------------------------------------------------
    def _full_m(self, r_m: np.ndarray) -> np.ndarray:
        self.n_model_calls += 1
        return self.model.gravitation_pf(r_m)

    def _set_anchor(self, lat: float, lon: float, h: float) -> None:
        body = self.body
        sl = math.sin(lat)
        w = math.sqrt(1.0 - body.e2 * sl * sl)
        r_n = body.a_m / w  # prime-vertical radius of curvature
        r_m = body.a_m * (1.0 - body.e2) / w**3  # meridian radius of curvature
        s = self.max_move_m
        self._anchor = (lat, lon, h, s / (r_m + h), s / ((r_n + h) * math.cos(lat)), s)
        self._nodes = {}

    def _node(self, key: tuple[int, int, int]) -> tuple[float, float, float]:
        val = self._nodes.get(key)
        if val is None:
            lat0, lon0, h0, dlat, dlon, dh = self._anchor
            lat = lat0 + key[0] * dlat
            lat = max(-0.5 * math.pi, min(0.5 * math.pi, lat))
            r = geodetic_to_pf(self.body, lat, lon0 + key[1] * dlon, h0 + key[2] * dh)
            val = tuple(float(v) for v in self._full_m(r) - self.reference.gravitation_pf(r))
            self._nodes[key] = val
        return val

    def _interpolated_m(self, lat: float, lon: float, h: float, r: np.ndarray) -> np.ndarray:
        if abs(lat) > _POLE_LAT_RAD:
            return self._full_m(r)
        if self._anchor is None:
            self._set_anchor(lat, lon, h)
        lat0, lon0, h0, dlat, dlon, dh = self._anchor
        stretch = math.cos(lat) / math.cos(lat0)
        if not 1.0 / _MAX_EAST_STRETCH < stretch < _MAX_EAST_STRETCH or len(self._nodes) + 8 > self.max_nodes:
            self._set_anchor(lat, lon, h)
            lat0, lon0, h0, dlat, dlon, dh = self._anchor
        x = (lat - lat0) / dlat
        y = math.remainder(lon - lon0, 2.0 * math.pi) / dlon
        z = (h - h0) / dh
        i, j, k = math.floor(x), math.floor(y), math.floor(z)
        fx, fy, fz = x - i, y - j, z - k
        ox = oy = oz = 0.0
        for di, wx in ((0, 1.0 - fx), (1, fx)):
            for dj, wy in ((0, 1.0 - fy), (1, fy)):
                for dk, wz in ((0, 1.0 - fz), (1, fz)):
                    wgt = wx * wy * wz
                    if wgt != 0.0:
                        nx, ny, nz = self._node((i + di, j + dj, k + dk))
                        ox += wgt * nx
                        oy += wgt * ny
                        oz += wgt * nz
        # the reference on the floats of this checked point (gravitation_pf's kernel without its array
        # checks and conversions, the same sums: a query on a moving path took 18.5 us, now 13)
        gx, gy, gz = self.reference._pf_floats(*r.tolist())
        return np.array([ox + gx, oy + gy, oz + gz])

    def _gravitation_m(self, lat: float, lon: float, h: float, r: np.ndarray | None = None
                       ) -> tuple[np.ndarray, np.ndarray]:
        """(r_m, gravitation in m) at a planetodetic point (``r`` its planet-fixed position if known)."""
        if r is None:
            r = geodetic_to_pf(self.body, lat, lon, h)
        site = self._site
        if site is not None and max(abs(a - b) for a, b in zip(r.tolist(), site[0].tolist())) <= _SAME_SITE_M:
            return r, site[1]
        if self._site is None:
            g = self._full_m(r)  # the first site is evaluated exactly and remembered
        else:
            g = self._interpolated_m(lat, lon, h, r)
        self._site = (r, g)
        return r, g

    def _check(self, lat_rad, lon_rad, h_m):
        return check_geodetic(self.body, lat_rad, lon_rad, h_m)

    # --- the GravityModel interface --------------------------------------------------------------
    def gravitation_l(self, lat_rad: float, lon_rad: float, h_m: float) -> np.ndarray:
        """Mass attraction (m/s^2) in east-north-up at a planetodetic point (as GravityModel)."""
        if self._passthrough:
            return self.model.gravitation_l(lat_rad, lon_rad, h_m)
        lat, lon, h = self._check(lat_rad, lon_rad, h_m)
        _, g = self._gravitation_m(lat, lon, h)
        return mat_lm(lat, lon) @ g

    def gravity_l(self, lat_rad: float, lon_rad: float, h_m: float) -> np.ndarray:
        """Gravity = gravitation + centrifugal about the planet-fixed z axis (m/s^2), east-north-up."""
        if self._passthrough:
            return self.model.gravity_l(lat_rad, lon_rad, h_m)
        lat, lon, h = self._check(lat_rad, lon_rad, h_m)
        r, g = self._gravitation_m(lat, lon, h)
        return mat_lm(lat, lon) @ (g + self._w2 * np.array([r[0], r[1], 0.0]))

    def gravitation_pf(self, r_m) -> np.ndarray:
        """Mass attraction (m/s^2) in frame ``m`` at a planet-fixed position (m)."""
        if self._passthrough:
            return self.model.gravitation_pf(r_m)
        r = np.asarray(r_m, dtype=float)
        if r.shape != (3,) or not np.all(np.isfinite(r)):
            raise SainsInputError("r_m", r_m, "must be three finite numbers (metres)")
        lat, lon, h = pf_to_geodetic(self.body, r)
        return self._gravitation_m(lat, lon, h, r)[1]

    def gravity_pf(self, r_m) -> np.ndarray:
        """Gravity = gravitation + centrifugal (m/s^2) in frame ``m``."""
        if self._passthrough:
            return self.model.gravity_pf(r_m)
        r = np.asarray(r_m, dtype=float)
        return self.gravitation_pf(r) + self._w2 * np.array([r[0], r[1], 0.0])

    def deflection_rad(self, lat_rad: float, lon_rad: float, h_m: float) -> tuple[float, float]:
        """``(xi_north_rad, eta_east_rad)`` of the (cached) gravity; definitions of
        :func:`sains.gravity.deflection_of_vertical`."""
        from .astronomic import deflection_from_gravity_m
        lat, lon, h = self._check(lat_rad, lon_rad, h_m)
        g_m = mat_lm(lat, lon).T @ self.gravity_l(lat, lon, h)
        if self.model.field is None:
            return 0.0, 0.0
        return deflection_from_gravity_m(lat, lon, g_m)

    def deflection(self, lat_rad: float, lon_rad: float, h_m: float) -> tuple[float, float]:
        """``(xi_north_arcsec, eta_east_arcsec)``, as :meth:`GravityModel.deflection`."""
        from .constants import ARCSEC
        xi, eta = self.deflection_rad(lat_rad, lon_rad, h_m)
        return xi / ARCSEC, eta / ARCSEC

    def describe(self) -> dict:
        """The wrapped model's record plus the cache settings."""
        out = dict(self.model.describe())
        out.update(cache="CachedGravity", max_move_m=self.max_move_m,
                   reference_degree=None if self.reference is None else self.reference.degree)
        return out
