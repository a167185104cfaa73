"""The Moon's orientation from the DE421 libration ephemeris (NAIF binary PCK), in the
principal-axis and mean-Earth frames, and as a rotation model a :class:`~sains.bodies.Body`
can carry (``get_body("moon", "moon_de421")``).  Kept apart from :mod:`sains.orientation`
so that :mod:`sains.bodies` can build that Body without importing the gravity code.
"""

from __future__ import annotations

import math

import numpy as np

from .errors import SainsInputError
from .kernels import resolve_kernel
from .rotation import PA_TO_ME_ARCSEC, RotationModel, mat_me_pa, rot1, rot3

__all__ = ["MoonOrientationDE421", "DE421MoonRotation", "rotation_vector", "MOON_PA_DE421_KERNEL", "DE421_MOON_PCK"]

MOON_PA_DE421_KERNEL = "moon_pa_de421_1900-2050.bpc"  # NAIF generic binary PCK, DE421 librations (sains/data)
_J2000_JD = 2451545.0  # J2000.0 TDB, Julian date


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


class MoonOrientationDE421:
    """The Moon's orientation from the DE421 libration angles (PA) and the DE421 PA -> ME rotation.

    Parameters
    ----------
    path : str or path, optional
        The binary PCK, default :data:`MOON_PA_DE421_KERNEL` in sains/data
        (covers 1900-01-01 to 2051-01-01 TDB).
    """

    def __init__(self, path=None):
        try:
            from jplephem.pck import PCK
        except ImportError as exc:  # pragma: no cover - jplephem is a dependency via skyfield
            raise SainsInputError("jplephem", "missing", "pip install jplephem") from exc
        p = resolve_kernel(MOON_PA_DE421_KERNEL if path is None else path)
        if not p.is_file():
            raise SainsInputError("kernel file", str(p), "does not exist")
        self.path = p
        self._pck = PCK.open(str(p))
        segs = [s for s in self._pck.segments if s.body == 31006]
        if not segs:
            raise SainsInputError("kernel file", str(p), "has no MOON_PA_DE421 (31006) segment")
        self._segments = segs
        self._mat_me_pa = mat_me_pa(PA_TO_ME_ARCSEC["DE421"])
        self.span_tdb_s = (min((s.initial_second for s in segs)), max((s.final_second for s in segs)))

    def euler_angles_rad(self, t_tdb_s: float) -> np.ndarray:
        """The kernel's three Euler angles (rad) at ``t_tdb_s`` (TDB s past J2000)."""
        t = float(t_tdb_s)
        for seg in self._segments:
            if seg.initial_second <= t <= seg.final_second:
                return np.asarray(seg.compute(_J2000_JD, t / 86400.0, False), dtype=float)
        lo, hi = self.span_tdb_s
        raise SainsInputError("t_tdb_s", t_tdb_s, f"allowed range is [{lo:g}, {hi:g}] for {self.path.name}")

    def mat_pa_j(self, t_tdb_s: float) -> np.ndarray:
        """J2000 to MOON_PA_DE421: ``R3(psi) R1(theta) R3(phi)``."""
        a = self.euler_angles_rad(t_tdb_s)
        return rot3(a[2]) @ rot1(a[1]) @ rot3(a[0])

    def mat_me_j(self, t_tdb_s: float) -> np.ndarray:
        """J2000 to MOON_ME_DE421 (the mean-Earth/polar-axis frame of DE421)."""
        return self._mat_me_pa @ self.mat_pa_j(t_tdb_s)

    def offset_from_iau_m(self, rotation: RotationModel, t_tdb_s: float) -> np.ndarray:
        """Rotation vector (rad, IAU_MOON components) from the IAU model's frame to MOON_ME_DE421.

        ``mat_mj_iau @ mat_me_j.T = exp([phi x])``, the convention of
        :func:`rotation_difference_m` with a = IAU, b = DE421 ME.
        """
        rot = getattr(rotation, "rotation", rotation)
        if rot.body_id != 301:
            raise SainsInputError("rotation", rot.body_id, "must be a lunar rotation model (301)")
        return rotation_vector(rot.mat_mj(t_tdb_s) @ self.mat_me_j(t_tdb_s).T)


class DE421MoonRotation:
    """The DE421 lunar orientation (mean-Earth frame) behind the interface of a
    :class:`~sains.rotation.RotationModel`, for a truth world that knows the Moon better than
    the IAU model does.  The mean spin rate (the filter's constant) is the IAU model's.

    ``mat_mj`` is :meth:`MoonOrientationDE421.mat_me_j`; the angular velocity comes from
    the central difference of ``mat_mj`` over +-1 s (the librations change over days, so the
    difference is exact to ~1e-16 rad/s).
    """

    def __init__(self, iau: RotationModel, orientation: MoonOrientationDE421 | None = None):
        self.iau = iau
        self.orientation = orientation or MoonOrientationDE421()
        self.body_id = iau.body_id
        self.source = DE421_MOON_PCK
        self.model = "DE421 lunar librations (NAIF moon_pa_de421_1900-2050.bpc) in the mean-Earth frame"

    @property
    def spin_rate_radps(self) -> float:
        return self.iau.spin_rate_radps

    def mat_mj(self, t_tdb_s: float) -> np.ndarray:
        return self.orientation.mat_me_j(t_tdb_s)

    def mat_mj_and_omega(self, t_tdb_s: float) -> tuple[np.ndarray, np.ndarray]:
        m = self.mat_mj(t_tdb_s)
        dm = (self.mat_mj(t_tdb_s + 1.0) - self.mat_mj(t_tdb_s - 1.0)) / 2.0
        w = -dm @ m.T  # [omega_m x] for d(mat_mj)/dt = -[omega_m x] mat_mj
        return m, np.array([0.5 * (w[2, 1] - w[1, 2]), 0.5 * (w[0, 2] - w[2, 0]), 0.5 * (w[1, 0] - w[0, 1])])


#: the name under which a Body takes the DE421 lunar orientation (``get_body("moon", DE421_MOON_PCK)``)
DE421_MOON_PCK = "moon_de421"
