"""IAU rotation models of the planets and satellites, read from a NAIF PCK.

The WGCCRE model (Seidelmann et al. 2002 for IAU 2000; Archinal et al. 2011
for IAU 2009, 2018 for IAU 2015) gives the pole's right ascension and
declination in ICRF and the angle W of the prime meridian:

    alpha0 = a0 + a1 T + a2 T^2 + sum_k A_k sin(theta_k)
    delta0 = d0 + d1 T + d2 T^2 + sum_k D_k cos(theta_k)
    W      = w0 + w1 d + w2 d^2 + sum_k W_k sin(theta_k)
    theta_k = sum_n c_kn T^n

with ``T`` Julian centuries and ``d`` days of TDB past J2000.  These are the
rules of NAIF's BODEUL and the ``BODYnnn_*`` kernel variables; the phase
angles come from the system barycentre's ``BODYbbb_NUT_PREC_ANGLES`` with
``BODYbbb_MAX_PHASE_DEGREE + 1`` coefficients each (default 2).  The
J2000-to-body-fixed rotation is

    mat_mj = R3(W) R1(pi/2 - delta0) R3(pi/2 + alpha0)

and the planet-centred inertial frame of the paper (MCI, frame ``i``) is the
part before ``R3(W)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .constants import ARCSEC, DAYS_PER_JULIAN_CENTURY, DEG, SECONDS_PER_DAY
from .errors import SainsInputError
from .kernels import read_text_kernel, resolve_kernel

__all__ = ["RotationModel", "load_rotation_model", "rot1", "rot2", "rot3", "PCK_MODELS", "PA_TO_ME_ARCSEC",
           "mat_me_pa"]

#: The report behind each NAIF generic PCK we ship.
PCK_MODELS = {
    "pck00008.tpc": "IAU 2000 (Seidelmann et al. 2002), NAIF pck00008.tpc",
    "pck00010.tpc": "IAU 2009 (Archinal et al. 2011), NAIF pck00010.tpc",
    "pck00011.tpc": "IAU 2015 (Archinal et al. 2018), NAIF pck00011.tpc",
}


def _cos_sin(angle_rad) -> tuple[float, float]:
    """cos and sin, in floats for a scalar (math gives numpy's results; faster arithmetic after)."""
    a = float(angle_rad)
    return math.cos(a), math.sin(a)


def rot1(angle_rad: float) -> np.ndarray:
    """Frame rotation about x by ``angle_rad`` (passive, as SPICE's ROTATE)."""
    c, s = _cos_sin(angle_rad)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, s], [0.0, -s, c]])


def rot2(angle_rad: float) -> np.ndarray:
    """Frame rotation about y by ``angle_rad`` (passive, as SPICE's ROTATE)."""
    c, s = _cos_sin(angle_rad)
    return np.array([[c, 0.0, -s], [0.0, 1.0, 0.0], [s, 0.0, c]])


def rot3(angle_rad: float) -> np.ndarray:
    """Frame rotation about z by ``angle_rad`` (passive, as SPICE's ROTATE)."""
    c, s = _cos_sin(angle_rad)
    return np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])


def _radians_floats(*deg: float) -> tuple[float, ...]:
    """``np.radians`` of each, in floats: its factor, pi / 180 (numpy's npy_radians)."""
    return tuple(float(d) * DEG for d in deg)


def _poly(coef: np.ndarray, x: float) -> tuple[float, float]:
    """Value and derivative of ``sum_n coef[n] x**n``."""
    val = sum(c * x**n for n, c in enumerate(coef))
    der = sum(n * c * x ** (n - 1) for n, c in enumerate(coef) if n)
    return float(val), float(der)


@dataclass(frozen=True)
class RotationModel:
    """IAU rotation elements of one body, in degrees (as in the PCK)."""

    body_id: int
    source: str  #: the kernel file name
    model: str  #: which IAU report, for the record of every result
    pole_ra_deg: tuple[float, ...]  #: polynomial in T (centuries)
    pole_dec_deg: tuple[float, ...]  #: polynomial in T
    pm_deg: tuple[float, ...]  #: polynomial in d (days)
    nut_ra_deg: tuple[float, ...]
    nut_dec_deg: tuple[float, ...]
    nut_pm_deg: tuple[float, ...]
    #: phase-angle polynomials in T, shape (n_angles, degree + 1), degrees
    angles_deg: tuple[tuple[float, ...], ...]

    @property
    def spin_rate_radps(self) -> float:
        """Mean sidereal rotation rate, the linear term of W (rad/s)."""
        return self.pm_deg[1] * DEG / SECONDS_PER_DAY

    def euler_angles(self, t_tdb_s: float) -> tuple[np.ndarray, np.ndarray]:
        """(alpha0, delta0, W) in radians and their rates in rad/s."""
        angles, rates = self._euler_floats(t_tdb_s)
        return np.array(angles), np.array(rates)

    def _euler_floats(self, t_tdb_s: float) -> tuple[tuple[float, ...], tuple[float, ...]]:
        """:meth:`euler_angles` as two tuples of floats (the same operations)."""
        d = t_tdb_s / SECONDS_PER_DAY
        T = d / DAYS_PER_JULIAN_CENTURY
        ra, dra = _poly(self.pole_ra_deg, T)
        dec, ddec = _poly(self.pole_dec_deg, T)
        w, dw = _poly(self.pm_deg, d)
        dra /= DAYS_PER_JULIAN_CENTURY  # per day
        ddec /= DAYS_PER_JULIAN_CENTURY
        if self.angles_deg:
            ang = np.asarray(self.angles_deg)
            powers = T ** np.arange(ang.shape[1])
            dpowers = np.array([n * T ** (n - 1) if n else 0.0 for n in range(ang.shape[1])])
            theta = np.radians(ang @ powers)
            dtheta = np.radians(ang @ dpowers) / DAYS_PER_JULIAN_CENTURY  # rad per day
            s, c = np.sin(theta), np.cos(theta)
            for coef, func, dfunc, which in (
                    (self.nut_ra_deg, s, c, 0), (self.nut_dec_deg, c, -s, 1), (self.nut_pm_deg, s, c, 2)):
                if not coef:
                    continue
                k = np.asarray(coef)
                n = min(len(k), len(theta))
                val = float(k[:n] @ func[:n])
                der = float(k[:n] @ (dfunc[:n] * dtheta[:n]))  # deg per day
                if which == 0:
                    ra, dra = ra + val, dra + der
                elif which == 1:
                    dec, ddec = dec + val, ddec + der
                else:
                    w, dw = w + val, dw + der
        angles = _radians_floats(ra, dec, w)
        rates = tuple(x / SECONDS_PER_DAY for x in _radians_floats(dra, ddec, dw))
        return angles, rates

    def mat_ij(self, t_tdb_s: float) -> np.ndarray:
        """J2000 to planet-centred inertial (MCI, pole of date)."""
        (ra, dec, _), _ = self.euler_angles(t_tdb_s)
        return rot1(np.pi / 2 - dec) @ rot3(np.pi / 2 + ra)

    def mat_mj(self, t_tdb_s: float) -> np.ndarray:
        """J2000 to planet-fixed."""
        return np.array(self.mat_mj_and_omega(t_tdb_s)[0])

    def mat_mj_and_omega(self, t_tdb_s: float) -> tuple[np.ndarray, np.ndarray]:
        """``mat_mj`` and the angular velocity of m relative to j, in m (rad/s); read-only arrays.

        The last answer is kept (beside the frozen fields, not one of them) and given again for the
        same time: a body's model is one instance per process (:func:`sains.bodies.get_body`), and
        the star camera, the filter and the vehicle ask for the same epochs in turn.
        """
        last = self.__dict__.get("_last")
        if last is not None and last[0] == t_tdb_s:
            return last[1], last[2]
        (ra, dec, w), (dra, ddec, dw) = self._euler_floats(t_tdb_s)
        # R3(W) R1(pi/2 - dec) R3(pi/2 + ra) and the rate (0, 0, dW) + R3(W) (-ddec, 0, 0) + R3(W) R1 (0, 0, dra),
        # multiplied out: the products of a rotation's zeros left out (a matrix product adds them, in an
        # order BLAS chooses)
        cw, sw = math.cos(w), math.sin(w)
        cb, sb = _cos_sin(np.pi / 2 - dec)
        ca, sa = _cos_sin(np.pi / 2 + ra)
        a = ((cw, sw * cb, sw * sb), (-sw, cw * cb, cw * sb), (0.0, -sb, cb))  # R3(W) R1
        mat = np.array([[r[0] * ca - r[1] * sa, r[0] * sa + r[1] * ca, r[2]] for r in a])
        omega_m = np.array([cw * -ddec + a[0][2] * dra, -sw * -ddec + a[1][2] * dra, dw + cb * dra])
        mat.setflags(write=False)
        omega_m.setflags(write=False)
        object.__setattr__(self, "_last", (float(t_tdb_s), mat, omega_m))
        return mat, omega_m

    def pole_and_w_deg(self, t_tdb_s: float) -> tuple[float, float, float]:
        """Pole RA, Dec and W in degrees (W reduced to [0, 360))."""
        (ra, dec, w), _ = self.euler_angles(t_tdb_s)
        return float(np.degrees(ra)), float(np.degrees(dec)), float(np.degrees(w) % 360.0)


def _floats(kv: dict, name: str, src: str, required: bool = True) -> tuple[float, ...]:
    if name not in kv:
        if required:
            raise SainsInputError("kernel file", src, f"does not define {name}")
        return ()
    vals = kv[name]
    if not all(isinstance(v, float) for v in vals):
        raise SainsInputError("kernel file", src, f"{name} must hold numbers")
    return tuple(vals)


def load_rotation_model(body_id: int, pck: str | Path = "pck00008.tpc") -> RotationModel:
    """The IAU rotation model of a body from a NAIF text PCK."""
    path = resolve_kernel(pck)
    kv = read_text_kernel(path)
    src = path.name
    pre = f"BODY{body_id}_"
    ra = _floats(kv, pre + "POLE_RA", src)
    dec = _floats(kv, pre + "POLE_DEC", src)
    pm = _floats(kv, pre + "PM", src)
    if len(ra) < 2 or len(dec) < 2 or len(pm) < 2:
        raise SainsInputError("kernel file", src, f"{pre}POLE_RA/POLE_DEC/PM need at least two terms")
    ref = kv.get(pre + "CONSTANTS_REF_FRAME")
    if ref is not None and ref[0] not in (1.0, "J2000"):
        raise SainsInputError("kernel file", src, f"{pre}CONSTANTS_REF_FRAME must be J2000 (1)")
    nra = _floats(kv, pre + "NUT_PREC_RA", src, required=False)
    ndec = _floats(kv, pre + "NUT_PREC_DEC", src, required=False)
    npm = _floats(kv, pre + "NUT_PREC_PM", src, required=False)
    angles: tuple[tuple[float, ...], ...] = ()
    if nra or ndec or npm:
        bary = body_id // 100 if body_id >= 100 else body_id
        raw = _floats(kv, f"BODY{bary}_NUT_PREC_ANGLES", src)
        deg = int(kv.get(f"BODY{bary}_MAX_PHASE_DEGREE", (1.0,))[0])
        width = deg + 1
        if len(raw) % width:
            raise SainsInputError("kernel file", src,
                                  f"BODY{bary}_NUT_PREC_ANGLES length {len(raw)} is not a multiple of {width}")
        angles = tuple(tuple(raw[i:i + width]) for i in range(0, len(raw), width))
        need = max(len(nra), len(ndec), len(npm))
        if need > len(angles):
            raise SainsInputError("kernel file", src,
                                  f"{pre}NUT_PREC_* use {need} angles, BODY{bary}_NUT_PREC_ANGLES has {len(angles)}")
    model = PCK_MODELS.get(path.name, f"IAU rotation elements from {path.name}")
    return RotationModel(body_id, src, model, ra, dec, pm, nra, ndec, npm, angles)


# --- PA -> ME rotation angles (arcsec about axes 3, 2, 1; SPICE TKFRAME ANGLES) -------------------
PA_TO_ME_ARCSEC = {
    "DE421": (67.92, 78.56, 0.30),  # NAIF moon_080317.tf TKFRAME_31007 (MOON_ME_DE421 rel. MOON_PA_DE421); Williams, Boggs & Folkner 2008, JPL IOM 335-JW,DB,WF-20080314-001
    "DE430": (67.573, 78.58, 0.285),  # Williams, Boggs & Folkner 2013, "DE430 Lunar Orbit, Physical Librations, and Surface Coordinates" (NAIF de430_moon_coord.pdf)
    "DE403": (63.8986, 79.0768, 0.1462),  # NAIF moon_060721.tf TKFRAME_31003 (MOON_ME_DE403 rel. MOON_PA_DE403)
}


def mat_me_pa(angles_arcsec: tuple[float, float, float] = PA_TO_ME_ARCSEC["DE421"]) -> np.ndarray:
    """Lunar principal-axes to mean-Earth rotation, ``x_ME = mat_me_pa @ x_PA``.

    ``mat_me_pa = R1(-a3) R2(-a2) R3(-a1)`` for SPICE TK-frame angles
    ``(a1, a2, a3)`` about axes ``(3, 2, 1)`` (the frame kernel's matrix
    ``[a1]_3 [a2]_2 [a3]_1`` maps ME to PA; this is its transpose).  ``Ri``
    are frame rotations as SPICE's ROTATE.  Verified against
    ``spiceypy.pxform('MOON_PA_DE421'-like, 'MOON_ME_DE421'-like)`` and the
    worked example of NAIF moon_080317.tf.

    Parameters
    ----------
    angles_arcsec : three floats
        ``TKFRAME_..._ANGLES`` in arcseconds; default DE421 (moon_080317.tf).
    """
    a1, a2, a3 = (float(x) * ARCSEC for x in angles_arcsec)
    return rot1(-a3) @ rot2(-a2) @ rot3(-a1)
