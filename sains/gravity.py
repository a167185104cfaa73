"""Gravity of Mars and the Moon: spherical harmonics, normal gravity, deflection.

What is here
============
* :func:`load_field` reads a fully normalized spherical-harmonic gravity field
  from a PDS SHADR ``.tab`` file (GMM-3, GRGM1200L) or a GMAT ``.cof`` file
  (LP165P) into a frozen :class:`GravityField`.
* :func:`gravitation_pf`, :func:`potential_pf` and :func:`gravity_pf` evaluate
  the field in *its own* body-fixed frame; :func:`gravitation_m` and
  :func:`gravity_m` evaluate it in the sains planet-fixed frame ``m``
  (``IAU_MARS`` / ``IAU_MOON``), applying the lunar PA -> ME rotation.
* :class:`GravityModel` is what the navigation blocks call:
  ``gravitation_l(lat_rad, lon_rad, h_m)`` in east-north-up, cheap at low
  degree.  ``'normal'`` selects the Somigliana normal gravity of the paper.
* :func:`normal_gravity`, :func:`normal_gravity_equator_pole`,
  :func:`deflection_of_vertical` and :func:`gravity_at` (the record that the
  ``sains gravity`` command prints).

The potential and its gradient
==============================
With ``theta`` the colatitude, ``lambda`` the longitude, ``t = cos(theta)``,
``u = sin(theta)`` and ``q = R_ref / r``::

    V = GM/r  sum_n q^n sum_m  Pbar_nm(t) (C_nm cos(m lambda) + S_nm sin(m lambda))

(the geodetic expansion of Heiskanen & Moritz 1967, ch. 1-2, with fully
normalized ("4 pi", geodesy, no Condon-Shortley phase) functions ``Pbar_nm``,
normalized so that their square averages to 1 over the sphere).
The acceleration is ``grad V``: ``g_r = dV/dr``, ``g_theta = (1/r) dV/dtheta``
(southward), ``g_lambda = dV/dlambda / (r u)`` (eastward).

Stability at the poles follows Holmes & Featherstone (2002, J. Geodesy 76,
279-299): the Legendre functions are recursed *with the sectorial factor
u^m divided out*, ``Ptilde_nm = Pbar_nm / u^m``, by the standard
forward-column recursion ("modified forward column" method)::

    Ptilde_mm = sqrt((2m+1)/(2m)) Ptilde_{m-1,m-1},  Ptilde_00 = 1, Ptilde_11 = sqrt(3)
    Ptilde_nm = a_nm t Ptilde_{n-1,m} - b_nm Ptilde_{n-2,m}
    a_nm = sqrt((2n-1)(2n+1) / ((n-m)(n+m)))
    b_nm = sqrt((2n+1)(n+m-1)(n-m-1) / ((n-m)(n+m)(2n-3)))

The powers ``u^m`` are applied only when summing over orders, so nothing
overflows or underflows spuriously and the 1/u of the east component and of
the latitude derivative cancel analytically.  The latitude derivative uses the
division-free identity (a standard consequence of the Legendre recurrences;
the usual first-derivative formula divides by u and is singular at the poles)::

    dPbar_n0/dtheta = -sqrt(n(n+1)/2) Pbar_n1
    dPbar_nm/dtheta = 1/2 [k_m sqrt((n+m)(n-m+1)) Pbar_{n,m-1} - sqrt((n-m)(n+m+1)) Pbar_{n,m+1}]

with ``k_1 = sqrt(2)`` and ``k_m = 1`` otherwise, so that
``dPbar_nm/dtheta = u^(m-1) * (finite)`` for ``m >= 1`` and ``u * (finite)``
for ``m = 0``: every term is finite at and near the poles (tested against
pyshtools at +-89.9 deg, and against central differences of the potential at
90, -90, 89.99999 and 89.9 deg, where it agrees to 1e-12 m/s^2; pyshtools'
MakeGravGridPoint divides by sin(theta), aborts at exactly +-90 deg and is
off by 3.5e-7 m/s^2 at 89.99999 deg).  At the exact pole the spherical basis vectors
are those of the longitude ``atan2(y, x) = 0``; the Cartesian result does not
depend on that choice.  Degree 0 reduces to ``-GM r / |r|^3`` to rounding.

The sums over degree are vectorised over all orders at once with numpy; the
recursion coefficients are computed once per degree and cached.  Below
degree ``_SCALAR_MAX_DEGREE`` a pure-Python scalar version of the same
formulas is faster (no numpy call overhead) and is used instead; the two
agree to 1e-14 relative (tested).

The field is a series valid outside the Brillouin sphere ``r > R_ref``.  At
the surface below ``R_ref`` (Mars' poles: 3376 km < 3396 km) it is the
analytic continuation everybody uses; at degree <= 165 that is harmless.

Lunar frames: the PA -> ME decision
===================================
GRGM1200L and LP165P are expanded in the Moon's principal-axes (PA) frame.
The sains frame ``m`` for the Moon is ``IAU_MOON``, which approximates the
mean-Earth/polar-axis (ME) frame (NAIF moon_080317.tf: IAU_MOON differs from
the DE421 ME frame by 0.0025 deg on average, 0.0051 deg peak, i.e. 76/155 m).
We therefore evaluate lunar fields as::

    g_m(r_m) = mat_mf @ g_PA(mat_mf.T @ r_m),     mat_mf = R1(-0.30") R2(-78.56") R3(-67.92")

i.e. the fixed DE421 PA -> ME rotation that NAIF publishes as the TK frame
MOON_ME_DE421 relative to MOON_PA_DE421 (moon_080317.tf,
``TKFRAME_31007_ANGLES = (67.92 78.56 0.30)`` arcsec about axes ``(3 2 1)``;
Williams, Boggs & Folkner 2008, JPL IOM 335-JW,DB,WF-20080314-001).  R1, R2,
R3 are frame (passive) rotations as SPICE's ROTATE.  The order and signs were
checked against SPICE: ``spiceypy.pxform(relative, defined)`` for a TK frame
with those ANGLES/AXES equals ``mat_mf`` to 2e-22, and the example in
moon_080317.tf (Earth seen from the Moon on 2008 MAR 17 20:10 UTC, MOON_PA
(379908.634, 33385.003, -12516.8859) km vs MOON_ME (379892.825, 33510.118,
-12661.5278) km) is reproduced to 0.4 m; the rotation angle is 103.85" as
the kernel states (0.0288473 deg, ~875 m on the surface).  Both checks are in
tests/test_gravity.py.

Why rotate at all: ignoring the rotation displaces the lunar field by
~0.87 km on the surface; at degree 165 (LP165P) that changes the deflection
of the vertical by up to 9.9 arcsec (rms 2.2"), at degree 20 (GRGM1200L) by
up to 1.0".  Why DE421 and not each field's own PA realization: the files do
not state their realization (the GRGM1200L label is silent; LP165P predates
DE421), the DE-dependent PA frames differ by arcseconds (PA->ME angles
63.90/79.08/0.15" for DE403, 67.92/78.56/0.30" for DE421, 67.57/78.58/0.29"
for DE430), and DE421 is the realization NAIF's generic lunar frame kernel
and its ME frame are tied to.  Measured bound (``benchmarks/bench_gravity.py
--pa-bound``: 10 named sites plus 500 random sites, h = 0): swapping DE421
for DE430 (a 0.35" frame change) moves the LP165P degree-165 deflection by at
most 0.031" (rms 0.006"), for DE403 (4.06") by at most 0.36" (rms 0.07"),
i.e. ~0.09" of deflection per arcsec of frame error; GRGM1200L at degree 20:
0.003" and 0.04".  The larger residual is that sains' lunar frame is
IAU_MOON, not the DE ME frame: its peak 0.0051 deg (18.4") offset moves the
degree-165 deflection by up to ~2.0" (rms 0.35"), degree 20 by 0.18".  That
is a property of the frame ``m``, not of this module, and is left alone.

Normal gravity
==============
The level ellipsoid's gravity on its surface is Somigliana's closed form
(H&M eq. 2-78) with ``gamma_e``, ``gamma_p`` from GM, omega, a, b (eqs. 2-73,
2-74 with ``q0`` eq. 2-58, ``q0'`` eq. 2-67 and ``m = omega^2 a^2 b/GM``
eq. 2-70); above it the second-order height series (H&M eq. 2-124).  For the
Moon ``a = b`` (a sphere, e' = 0): ``q0`` and ``q0'`` are evaluated from their
Maclaurin series in e', so ``e' q0'/q0 -> 3`` and
``gamma_e = GM/a^2 (1 - 3m/2)``, ``gamma_p = GM/a^2 (1 + m)``: finite and the
continuous limit of the ellipsoidal formulas.
"""

from __future__ import annotations

import ctypes
import hashlib
import math
import os
from dataclasses import dataclass, replace
from functools import lru_cache
from pathlib import Path

import numpy as np

from . import native
from .bodies import Body
from .constants import ARCSEC
from .errors import SainsInputError, check_finite, check_range
from .geodesy import mat_lm, pf_to_geodetic
from .rotation import PA_TO_ME_ARCSEC, mat_me_pa  # noqa: F401  (re-exported: the lunar PA -> ME rotation)

__all__ = [
    "GravityField", "GravityModel", "FIELD_KEYS", "PA_TO_ME_ARCSEC", "load_field",
    "mat_me_pa", "with_pa_to_me", "gravitation_pf", "potential_pf", "gravity_pf",
    "gravitation_m", "gravity_m", "centrifugal_pf", "normal_gravity",
    "normal_gravity_equator_pole", "deflection_of_vertical", "gravity_at",
]

_DATA_DIR = Path(__file__).resolve().parent / "data"

#: The realization used for lunar fields unless :func:`with_pa_to_me` says otherwise.
DEFAULT_PA_TO_ME = "DE421"

#: Built-in fields: file in sains/data, body, coefficient frame, authority.
FIELD_KEYS = {
    "gmm3": dict(
        file="gmm3_120_sha.tab", body="mars", frame="body-fixed",
        authority="GMM-3, NASA GSFC (Genova et al. 2016, Icarus 272, 228-245, "
                  "doi:10.1016/j.icarus.2016.02.050); PDS MRO-M-RSS-5-SDP-V1.0 shadr/gmm3_120_sha.tab"),
    "grgm1200l": dict(
        file="gggrx_1200l_sha_20x20.tab", body="moon", frame="principal-axis",
        authority="GRGM1200L, NASA GSFC GRAIL team (Goossens et al. 2021); PDS GRAIL-L-LGRS-5-RDR-V1.0 "
                  "GGGRX_1200L_SHA.TAB, truncated to degree and order 20 by a third party"),
    "lp165p": dict(
        file="LP165P.cof", body="moon", frame="principal-axis",
        authority="LP165P, JPL (Konopliv et al. 2001, Icarus 150, 1-18); PDS LP-L-RSS-5-GRAVITY-V1.0 "
                  "jgl165p1.sha, reformatted for NASA GSFC GMAT (GMAT R2016a data/gravity/luna)"),
}

# GM of each body to within 1 %, only to tell which body a user-supplied file belongs to.
_GM_GUESS_M3PS2 = {"mars": 4.2828e13, "moon": 4.9028e12}

#: Up to this degree :class:`GravityModel` uses the pure-Python scalar kernel.
_SCALAR_MAX_DEGREE = 14


# =====================================================================================================
# Rotations
# =====================================================================================================

# =====================================================================================================
# Fields and files
# =====================================================================================================

@dataclass(frozen=True, eq=False)
class GravityField:
    """A fully normalized spherical-harmonic gravity field (immutable).

    ``C[n, m]``, ``S[n, m]`` (shape ``(n_max+1, n_max+1)``, zero above the
    diagonal, ``C[0, 0] = 1``, read-only) are the 4-pi normalized (geodesy,
    no Condon-Shortley phase) coefficients of the module-docstring series, referred to
    ``gm_m3ps2`` and ``r_ref_m``.  ``mat_mf`` maps vectors from the frame of
    the coefficients (``frame``) to the sains planet-fixed frame ``m``: the
    identity for Mars, the DE421 PA -> ME rotation for the Moon.
    """

    name: str  #: key ('gmm3', 'grgm1200l', 'lp165p') or the file stem
    source: str  #: file name and authority / citation
    body: str | None  #: 'mars', 'moon' or None when unknown
    gm_m3ps2: float
    r_ref_m: float
    n_max: int  #: degree of the arrays (the file's true maximum, or the requested degree)
    C: np.ndarray
    S: np.ndarray
    frame: str  #: 'body-fixed' or 'principal-axis'
    mat_mf: np.ndarray  #: field frame -> sains frame m
    pa_to_me: str  #: which PA->ME realization mat_mf is ('none' for body-fixed fields)
    file_name: str
    file_sha256: str
    file_n_max: int  #: the true maximum degree of the file's rows
    header_n_max: int  #: what the file's header claims (GRGM1200L's says 1199)
    file_rows: int  #: number of coefficient rows read from the file

    def describe(self) -> dict:
        """A JSON-ready record of the field in use."""
        return {
            "field": self.name, "source": self.source, "body": self.body,
            "gm_m3ps2": self.gm_m3ps2, "r_ref_m": self.r_ref_m, "n_max": self.n_max,
            "frame": self.frame, "pa_to_me": self.pa_to_me, "file": self.file_name,
            "file_sha256": self.file_sha256, "file_n_max": self.file_n_max,
            "header_n_max": self.header_n_max, "file_rows": self.file_rows,
        }


def _bad(path_name: str, lineno: int, line: str, allowed: str) -> SainsInputError:
    return SainsInputError(f"{path_name} line {lineno}", line.strip(), allowed)


def _to_float(tok: str) -> float:
    """Fortran-style float (``D`` exponent allowed), finite."""
    x = float(tok.strip().replace("D", "E").replace("d", "e"))
    if not math.isfinite(x):
        raise ValueError(tok)
    return x


def _to_int(tok: str) -> int:
    tok = tok.strip()
    if not tok or not tok.lstrip("+-").isdigit():
        raise ValueError(tok)
    return int(tok)


def _parse_shadr(text: str, name: str) -> dict:
    """PDS SHADR: a header record ``R_ref[km], GM[km^3/s^2], sigma_GM, degree, order,
    normalization, ref_lon, ref_lat`` then rows ``l, m, C, S, sigma_C, sigma_S``."""
    lines = text.splitlines()
    header = None
    rows = []
    for k, line in enumerate(lines, start=1):
        if not line.strip():
            continue
        fields = line.split(",")
        if header is None:
            if len(fields) < 6:
                raise _bad(name, k, line, "a SHADR header needs 8 comma-separated fields "
                           "R_ref_km, GM_km3ps2, sigma_GM, degree, order, normalization, ref_lon, ref_lat")
            try:
                r_km, gm_km, _ = (_to_float(f) for f in fields[:3])
                deg, order, norm = (_to_int(f) for f in fields[3:6])
            except ValueError:
                raise _bad(name, k, line, "a SHADR header needs numbers R_ref_km, GM_km3ps2, sigma_GM "
                           "and integers degree, order, normalization") from None
            if not (r_km > 0.0 and gm_km > 0.0 and deg >= 0 and order >= 0):
                raise _bad(name, k, line, "a SHADR header needs R_ref > 0, GM > 0, degree >= 0, order >= 0")
            if norm != 1:
                raise _bad(name, k, line, "normalization flag must be 1 (fully normalized coefficients)")
            header = (r_km * 1e3, gm_km * 1e9, deg)
            continue
        if len(fields) != 6:
            raise _bad(name, k, line, f"expected 6 comma-separated columns l, m, C, S, sigma_C, sigma_S, "
                       f"got {len(fields)}")
        try:
            n, m = _to_int(fields[0]), _to_int(fields[1])
            c, s = _to_float(fields[2]), _to_float(fields[3])
            _to_float(fields[4]), _to_float(fields[5])
        except ValueError:
            raise _bad(name, k, line, "expected integers l, m and finite numbers C, S, sigma_C, sigma_S") from None
        rows.append((k, line, n, m, c, s))
    if header is None:
        raise SainsInputError(name, "empty", "a SHADR file needs a header record and coefficient rows")
    r_ref_m, gm_m3ps2, header_deg = header
    return _assemble(name, rows, r_ref_m, gm_m3ps2, header_deg)


def _parse_cof(text: str, name: str) -> dict:
    """GMAT .cof, fixed columns as GMAT's ``GravityFileUtil::ReadCofFile``: record type in
    columns 1-8; ``POTFIELD`` degree (9-11), order (12-14), then ``int GM[m^3/s^2] R[m] flag``;
    ``RECOEF`` n (9-11), m (12-14), C (18-38), S (39-59, may be blank); ``END``; lines
    starting with ``C`` (COMMENT, CCCC...) are comments."""
    header = None
    rows = []
    ended = False
    for k, line in enumerate(text.splitlines(), start=1):
        if not line.strip() or line[0] == "C":
            continue
        kind = line[:8].strip()
        if kind == "END":
            ended = True
            break
        if kind == "POTFIELD":
            if header is not None:
                raise _bad(name, k, line, "only one POTFIELD record is allowed")
            try:
                deg, _ = _to_int(line[8:11]), _to_int(line[11:14])
                rest = line[14:].split()
                if len(rest) < 3:
                    raise ValueError(line)
                gm, r_ref = _to_float(rest[1]), _to_float(rest[2])
            except ValueError:
                raise _bad(name, k, line, "POTFIELD needs degree (cols 9-11), order (12-14), "
                           "then an integer, GM [m^3/s^2] and R_ref [m]") from None
            if not (gm > 0.0 and r_ref > 0.0 and deg >= 0):
                raise _bad(name, k, line, "POTFIELD needs GM > 0, R_ref > 0, degree >= 0")
            header = (r_ref, gm, deg)
            continue
        if kind == "RECOEF":
            if header is None:
                raise _bad(name, k, line, "RECOEF before the POTFIELD record")
            try:
                n, m = _to_int(line[8:11]), _to_int(line[11:14])
                c = _to_float(line[14:38])
                s_txt = line[38:59]
                s = _to_float(s_txt) if s_txt.strip() else 0.0
                if line[59:].strip():
                    raise ValueError(line)
            except ValueError:
                raise _bad(name, k, line, "RECOEF needs n (cols 9-11), m (12-14), C (15-38) "
                           "and optional S (39-59), nothing after") from None
            rows.append((k, line, n, m, c, s))
            continue
        raise _bad(name, k, line, "expected a POTFIELD, RECOEF, END or comment (C...) record")
    if header is None:
        raise SainsInputError(name, "no POTFIELD", "a GMAT .cof file needs a POTFIELD record")
    if not ended:
        raise SainsInputError(name, "no END", "a GMAT .cof file must end with an END record")
    r_ref_m, gm_m3ps2, header_deg = header
    return _assemble(name, rows, r_ref_m, gm_m3ps2, header_deg)


def _assemble(name, rows, r_ref_m, gm_m3ps2, header_deg) -> dict:
    if not rows:
        raise SainsInputError(name, "no coefficients", "the file must contain coefficient rows")
    for k, line, n, m, c, s in rows:
        if not (0 <= m <= n <= header_deg):
            raise _bad(name, k, line, f"need 0 <= m <= l <= {header_deg} (the header's degree)")
    n_true = max(r[2] for r in rows)
    C = np.zeros((n_true + 1, n_true + 1))
    S = np.zeros((n_true + 1, n_true + 1))
    seen = np.zeros((n_true + 1, n_true + 1), dtype=bool)
    for k, line, n, m, c, s in rows:
        if seen[n, m]:
            raise _bad(name, k, line, f"duplicate coefficient l={n}, m={m}")
        seen[n, m] = True
        C[n, m] = c
        S[n, m] = s
    if seen[0, 0] and C[0, 0] != 1.0:
        raise SainsInputError(f"{name} C00", C[0, 0], "must be 1 (GM is taken from the header)")
    C[0, 0] = 1.0
    S[:, 0] = 0.0
    C.setflags(write=False)
    S.setflags(write=False)
    return dict(C=C, S=S, r_ref_m=r_ref_m, gm_m3ps2=gm_m3ps2, header_n_max=header_deg,
                file_n_max=n_true, n_rows=len(rows))


#: layout version of the parsed-field cache (bump when a parser's output changes)
_FIELD_CACHE_VERSION = 1
_FIELD_SCALARS = {"r_ref_m": float, "gm_m3ps2": float, "header_n_max": int, "file_n_max": int, "n_rows": int}


def _field_cache_file(digest: str) -> Path:
    """The parsed field of the file with content ``sha256 = digest``, beside the catalogue cache."""
    from .kernels import cache_dir  # not through the almanac: a run of FMUs needs no almanac in its host

    return cache_dir() / f"field-{digest[:32]}-v{_FIELD_CACHE_VERSION}.npz"


def _read_field_cache(digest: str) -> dict | None:
    """The cached parse of a file by its content hash, or None (absent, stale or damaged)."""
    import zipfile

    try:
        with np.load(_field_cache_file(digest), allow_pickle=False) as z:
            if str(z["sha256"]) != digest:
                return None
            out = {k: conv(z[k]) for k, conv in _FIELD_SCALARS.items()}
            C, S = np.array(z["C"], dtype=np.float64), np.array(z["S"], dtype=np.float64)
    except FileNotFoundError:
        return None
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile):  # a damaged cache: parse again
        return None
    n = out["file_n_max"]
    if C.shape != S.shape or C.ndim != 2 or C.shape[0] != C.shape[1] or C.shape[0] < n + 1:
        return None
    C.setflags(write=False)
    S.setflags(write=False)
    return {"C": C, "S": S, **out, "sha256": digest}


def _write_field_cache(parsed: dict) -> None:
    """Write atomically; a cache that cannot be written only costs the next start a parse."""
    from .kernels import write_cache_file

    write_cache_file(_field_cache_file(parsed["sha256"]), lambda fh: np.savez(
        fh, sha256=np.array(parsed["sha256"]), C=parsed["C"], S=parsed["S"],
        **{k: np.array(parsed[k]) for k in _FIELD_SCALARS}))


@lru_cache(maxsize=16)
def _parse_file_cached(path: str, size: int, mtime_ns: int) -> dict:
    """Parse once per (path, size, mtime) in a process, and once per file content on this machine.

    The parsed coefficients are cached on disk (``.npz``, no pickle) under the sha256 of the
    file's bytes: a changed file has another hash and is parsed again, whatever its name or
    time stamps (parsing GMM-3 costs ~0.1 s, in every process and every FMU that loads it).
    """
    raw = Path(path).read_bytes()
    name = Path(path).name
    digest = hashlib.sha256(raw).hexdigest()
    cached = _read_field_cache(digest)
    if cached is not None:
        return cached
    try:
        text = raw.decode("ascii")
    except UnicodeDecodeError:
        raise SainsInputError(name, "binary", "a gravity file must be ASCII text") from None
    head = next((ln for ln in text.splitlines() if ln.strip()), "")
    if name.lower().endswith(".cof") or head.startswith(("COMMENT", "POTFIELD", "CCCC")):
        out = _parse_cof(text, name)
    else:
        out = _parse_shadr(text, name)
    out["sha256"] = digest
    _write_field_cache(out)
    return out


def _guess_body(gm_m3ps2: float) -> str | None:
    for body, gm in _GM_GUESS_M3PS2.items():
        if abs(gm_m3ps2 / gm - 1.0) < 0.01:
            return body
    return None


@lru_cache(maxsize=64)
def _load_field_cached(key: str, path: str, size: int, mtime_ns: int, degree: int | None) -> GravityField:
    parsed = _parse_file_cached(path, size, mtime_ns)
    file_name = Path(path).name
    n_file = parsed["file_n_max"]
    if degree is None:
        n = n_file
    else:
        if not 0 <= degree <= n_file:
            raise SainsInputError("degree", degree, f"allowed range is [0, {n_file}] for {file_name}")
        n = degree
    facts = FIELD_KEYS.get(key)
    if facts is not None:
        body, frame, authority = facts["body"], facts["frame"], facts["authority"]
    else:
        body = _guess_body(parsed["gm_m3ps2"])
        # Lunar fields (LP, GRAIL) are conventionally expanded in the PA frame.
        frame = "principal-axis" if body == "moon" else "body-fixed"
        authority = "user-supplied file"
    C = parsed["C"][: n + 1, : n + 1].copy()
    S = parsed["S"][: n + 1, : n + 1].copy()
    C.setflags(write=False)
    S.setflags(write=False)
    if frame == "principal-axis":
        mat_mf, pa = mat_me_pa(PA_TO_ME_ARCSEC[DEFAULT_PA_TO_ME]), DEFAULT_PA_TO_ME
    else:
        mat_mf, pa = np.eye(3), "none"
    mat_mf.setflags(write=False)
    return GravityField(
        name=key if facts is not None else Path(path).stem, source=f"{file_name}: {authority}",
        body=body, gm_m3ps2=parsed["gm_m3ps2"], r_ref_m=parsed["r_ref_m"], n_max=n, C=C, S=S,
        frame=frame, mat_mf=mat_mf, pa_to_me=pa, file_name=file_name,
        file_sha256=parsed["sha256"], file_n_max=n_file, header_n_max=parsed["header_n_max"],
        file_rows=parsed["n_rows"])


def _check_int_degree(degree, hi: int | None, what: str) -> int | None:
    if degree is None:
        return None
    if isinstance(degree, bool) or not isinstance(degree, (int, np.integer)):
        allowed = f"must be an integer in [0, {hi}] for {what}" if hi is not None else "must be an integer >= 0"
        raise SainsInputError("degree", degree, allowed)
    d = int(degree)
    if d < 0 or (hi is not None and d > hi):
        raise SainsInputError("degree", degree, f"allowed range is [0, {hi}] for {what}")
    return d


def load_field(key_or_path: str | os.PathLike, degree: int | None = None) -> GravityField:
    """Load a gravity field by key or path, truncated to ``degree``.

    Parameters
    ----------
    key_or_path : str or path
        ``'gmm3'`` (Mars GMM-3, 120x120), ``'grgm1200l'`` (Moon GRGM1200L,
        truncated to 20x20) or ``'lp165p'`` (Moon LP165P, 165x165), any case;
        or a path to a PDS SHADR ``.tab`` file or a GMAT ``.cof`` file.
    degree : int, optional
        Truncation degree and order; default the file's true maximum (the
        highest degree of its rows, not its header: GRGM1200L's header says
        1199 but the vendored file stops at 20).

    Returns
    -------
    GravityField
        Immutable; the same object is returned for the same file and degree.

    Raises
    ------
    SainsInputError
        Unknown key, missing or malformed file (bad header, bad row, wrong
        column count, non-numeric value, duplicate or out-of-range (l, m)),
        or ``degree`` outside ``[0, file maximum]``.
    """
    if isinstance(key_or_path, (str, os.PathLike)) and str(key_or_path).strip().lower() in FIELD_KEYS:
        key = str(key_or_path).strip().lower()
        path = _DATA_DIR / FIELD_KEYS[key]["file"]
    elif isinstance(key_or_path, (str, os.PathLike)):
        key = ""
        path = Path(key_or_path).expanduser()
    else:
        raise SainsInputError("gravity field", key_or_path,
                              "allowed values are " + ", ".join(FIELD_KEYS) + " or a path to a .tab/.cof file")
    try:
        st = path.resolve().stat()
    except OSError:
        allowed = ("allowed values are " + ", ".join(FIELD_KEYS) + " or a path to an existing .tab/.cof file")
        raise SainsInputError("gravity field", str(key_or_path), allowed) from None
    if not path.is_file():
        raise SainsInputError("gravity field", str(key_or_path), "must be a file")
    d = _check_int_degree(degree, None, path.name)
    return _load_field_cached(key, str(path.resolve()), st.st_size, st.st_mtime_ns, d)


def with_pa_to_me(field: GravityField, realization: str) -> GravityField:
    """The same lunar field with another PA -> ME rotation ('DE421', 'DE430', 'DE403', 'none').

    For studying the frame residual; 'none' treats the PA coefficients as if
    they were ME (wrong by ~104 arcsec, kept only for comparison).
    """
    if field.frame != "principal-axis":
        raise SainsInputError("field", field.name, "PA->ME realizations apply only to principal-axis fields")
    choices = list(PA_TO_ME_ARCSEC) + ["none"]
    if realization not in choices:
        raise SainsInputError("realization", realization, "allowed values are " + ", ".join(choices))
    mat = np.eye(3) if realization == "none" else mat_me_pa(PA_TO_ME_ARCSEC[realization])
    mat.setflags(write=False)
    return replace(field, mat_mf=mat, pa_to_me=realization)


def _as_field(field) -> GravityField:
    return field if isinstance(field, GravityField) else load_field(field)


# =====================================================================================================
# Spherical-harmonic kernels
# =====================================================================================================

class _Tables:
    """Recursion and derivative coefficients for one maximum degree (see the module docstring)."""

    def __init__(self, N: int):
        n = np.arange(N + 1, dtype=float)[:, None]
        m = np.arange(N + 1, dtype=float)[None, :]
        with np.errstate(divide="ignore", invalid="ignore"):
            a = np.sqrt((2 * n - 1) * (2 * n + 1) / ((n - m) * (n + m)))
            b = np.sqrt((2 * n + 1) * (n + m - 1) * (n - m - 1) / ((n - m) * (n + m) * (2 * n - 3)))
            alpha = np.sqrt((n + m) * (n - m + 1))
            beta = np.sqrt((n - m) * (n + m + 1))
        a = np.where(m <= n - 1, a, 0.0)
        b = np.where(m <= n - 2, b, 0.0)
        alpha = np.where((m >= 1) & (m <= n), alpha, 0.0)
        if N >= 1:
            alpha[:, 1] *= math.sqrt(2.0)
        beta = np.where(m <= n, beta, 0.0)
        sect = np.ones(N + 1)
        for k in range(1, N + 1):
            sect[k] = sect[k - 1] * (math.sqrt(3.0) if k == 1 else math.sqrt((2 * k + 1) / (2 * k)))
        # Row-padded copies (one extra zero column) so that the recursion is one slice-free op.
        self.N = N
        self.a = np.zeros((N + 1, N + 2))
        self.a[:, : N + 1] = a
        self.b = np.zeros((N + 1, N + 2))
        self.b[:, : N + 1] = b
        self.sect = sect
        self.half_alpha = 0.5 * alpha[:, 1:]
        self.half_beta = 0.5 * beta[:, 1:]
        self.gamma = np.sqrt(n[:, 0] * (n[:, 0] + 1) / 2.0)
        self.n = n[:, 0].copy()
        self.n1 = self.n + 1.0
        self.m = m[0].copy()
        # Python lists for the scalar kernel.
        self.rows = [[(float(a[k, j]), float(b[k, j]), float(0.5 * alpha[k, j]), float(0.5 * beta[k, j]))
                      for j in range(k + 1)] for k in range(N + 1)]
        self.sect_list = [float(x) for x in sect]
        self.gamma_list = [float(x) for x in self.gamma]


@lru_cache(maxsize=None)
def _tables(N: int) -> _Tables:
    return _Tables(N)


def _sph(x: float, y: float, z: float):
    """Spherical coordinates of a point: ``r``, ``cos`` and ``sin`` of the colatitude, ``cos`` and ``sin``
    of the longitude.  The radii are square roots of sums of squares written out (``math.hypot`` is
    CPython's own algorithm, which a C kernel could not follow: sains/native/gravity_sh.c forms them
    the same way)."""
    rho = math.sqrt(x * x + y * y)
    r = math.sqrt(rho * rho + z * z)
    t, u = z / r, rho / r
    if rho > 0.0:
        cl, sl = x / rho, y / rho
    else:
        cl, sl = 1.0, 0.0
    return r, t, u, cl, sl


def _sh_numpy(C: np.ndarray, S: np.ndarray, gm: float, r_ref: float, N: int,
              x: float, y: float, z: float) -> tuple[float, float, float, float]:
    """(V, g_x, g_y, g_z) by the u^m-factored recursion, vectorised over orders."""
    T = _tables(N)
    r, t, u, cl, sl = _sph(x, y, z)
    q = r_ref / r
    P = np.zeros((N + 1, N + 2))
    P[0, 0] = 1.0
    if N >= 1:
        at = T.a * t
        P[1] = at[1] * P[0]
        P[1, 1] = T.sect[1]
        for k in range(2, N + 1):
            np.multiply(at[k], P[k - 1], out=P[k])
            P[k] -= T.b[k] * P[k - 2]
            P[k, k] = T.sect[k]
    Pm = P[:, : N + 1]
    D = np.empty((N + 1, N + 1))
    D[:, 0] = -T.gamma * P[:, 1]
    if N >= 1:
        D[:, 1:] = T.half_alpha * P[:, :N] - (u * u) * (T.half_beta * P[:, 2:])
    qn = q ** T.n
    W = np.vstack((qn, qn * T.n1))
    AC = W @ (C * Pm)  # rows: sum_n q^n C P, sum_n (n+1) q^n C P
    AS = W @ (S * Pm)
    tC = qn @ (C * D)
    tS = qn @ (S * D)
    lam = math.atan2(sl, cl)
    ml = T.m * lam
    cm, sm = np.cos(ml), np.sin(ml)
    um = u ** T.m
    pw = np.empty(N + 1)  # power of u that multiplies dPbar/dtheta's finite part
    pw[0] = u
    pw[1:] = um[:-1]
    pe = np.zeros(N + 1)  # m u^(m-1) for the east component
    pe[1:] = T.m[1:] * um[:-1]
    gm_r2 = gm / (r * r)
    V = gm / r * float(um @ (AC[0] * cm + AS[0] * sm))
    g_r = -gm_r2 * float(um @ (AC[1] * cm + AS[1] * sm))
    g_t = gm_r2 * float(pw @ (tC * cm + tS * sm))
    g_l = gm_r2 * float(pe @ (AS[0] * cm - AC[0] * sm))
    h = g_r * u + g_t * t
    return V, h * cl - g_l * sl, h * sl + g_l * cl, g_r * t - g_t * u


class _Rows(list):
    """:func:`_coeff_rows`: per degree, the tuples (C, S, a, b, alpha/2, beta/2) of the scalar kernel
    (a list of lists), and ``flat``: the same numbers, then the tables' ``sect`` and ``gamma`` to
    degree N, in one array for the compiled kernel (``sains/native/gravity_sh.c``)."""

    flat: np.ndarray
    flat_address: int


def _coeff_rows(C: np.ndarray, S: np.ndarray, N: int) -> _Rows:
    """Per-degree Python tuples (C, S, a, b, alpha/2, beta/2) for the scalar kernel."""
    T = _tables(N)
    rows = _Rows([[(float(C[k, j]), float(S[k, j])) + T.rows[k][j] for j in range(k + 1)] for k in range(N + 1)])
    rows.flat = np.array([v for row in rows for term in row for v in term]
                         + T.sect_list[: N + 1] + T.gamma_list[: N + 1], dtype=np.float64)
    rows.flat.setflags(write=False)
    rows.flat_address = rows.flat.ctypes.data
    return rows


def _sh_scalar(rows: _Rows, T: _Tables, gm: float, r_ref: float, N: int,
               x: float, y: float, z: float) -> tuple[float, float, float, float]:
    """:func:`_sh_scalar_py`, in C where :mod:`sains.native` is built: the same bits, 5-10 times faster."""
    sh = native.SH_SCALAR
    if sh is None or N > native.SH_MAX_DEGREE:
        return _sh_scalar_py(rows, T, gm, r_ref, N, x, y, z)
    r, t, u, cl, sl = _sph(x, y, z)
    out = _DOUBLE4()
    sh(rows.flat_address, N, gm, r_ref, r, t, u, cl, sl, out)
    return out[0], out[1], out[2], out[3]


_DOUBLE4 = ctypes.c_double * 4


def _sh_scalar_py(rows, T: _Tables, gm: float, r_ref: float, N: int,
                  x: float, y: float, z: float) -> tuple[float, float, float, float]:
    """Same formulas as :func:`_sh_numpy` in plain Python floats (fast at low degree): the reference
    of the compiled kernel."""
    r, t, u, cl, sl = _sph(x, y, z)
    q = r_ref / r
    u2 = u * u
    # u^m cos(m lambda), u^m sin(m lambda); the theta-power (u for m=0, u^(m-1) else); m u^(m-1).
    cu = [1.0] * (N + 1)
    su = [0.0] * (N + 1)
    ct = [u] * (N + 1)
    st = [0.0] * (N + 1)
    ce = [0.0] * (N + 1)
    se = [0.0] * (N + 1)
    cmv, smv, upow = 1.0, 0.0, 1.0  # cos, sin of (m-1) lambda and u^(m-1)
    for m in range(1, N + 1):
        ct[m] = upow * (cmv * cl - smv * sl)
        st[m] = upow * (smv * cl + cmv * sl)
        cmv, smv = cmv * cl - smv * sl, smv * cl + cmv * sl
        ce[m] = m * upow * cmv
        se[m] = m * upow * smv
        upow *= u
        cu[m] = upow * cmv
        su[m] = upow * smv
    ct[0] = u
    sect, gam = T.sect_list, T.gamma_list
    v_sum = r_sum = t_sum = e_sum = 0.0
    p2: list[float] = []
    p1 = [1.0]
    # n = 0: V and g_r get C00; the theta and east parts vanish.
    c00 = rows[0][0][0]
    v_sum = c00
    r_sum = c00
    qn = 1.0
    for n in range(1, N + 1):
        qn *= q
        rown = rows[n]
        row = [0.0] * (n + 2)
        for m in range(n - 1):
            a, b = rown[m][2], rown[m][3]
            row[m] = a * t * p1[m] - b * p2[m]
        row[n - 1] = rown[n - 1][2] * t * p1[n - 1]
        row[n] = sect[n]
        cc, ss = rown[0][0], rown[0][1]
        vn = cc * row[0]
        tn = cc * (-gam[n] * row[1]) * u
        en = 0.0
        for m in range(1, n + 1):
            cc, ss, _, _, ha, hb = rown[m]
            p = row[m]
            d = ha * row[m - 1] - hb * u2 * row[m + 1]
            vn += (cc * cu[m] + ss * su[m]) * p
            tn += (cc * ct[m] + ss * st[m]) * d
            en += (ss * ce[m] - cc * se[m]) * p
        v_sum += qn * vn
        r_sum += (n + 1) * qn * vn
        t_sum += qn * tn
        e_sum += qn * en
        p2, p1 = p1, row
    gm_r2 = gm / (r * r)
    V = gm / r * v_sum
    g_r = -gm_r2 * r_sum
    g_t = gm_r2 * t_sum
    g_l = gm_r2 * e_sum
    h = g_r * u + g_t * t
    return V, h * cl - g_l * sl, h * sl + g_l * cl, g_r * t - g_t * u


def _check_position(r_m, field: GravityField) -> tuple[float, float, float]:
    try:
        v = np.asarray(r_m, dtype=float)
    except (TypeError, ValueError):
        raise SainsInputError("r_m", r_m, "must be three finite numbers (metres)") from None
    if v.shape != (3,) or not np.all(np.isfinite(v)):
        raise SainsInputError("r_m", r_m, "must be three finite numbers (metres)")
    x, y, z = float(v[0]), float(v[1]), float(v[2])
    r = math.sqrt(x * x + y * y + z * z)
    if r < 0.5 * field.r_ref_m:
        raise SainsInputError("|r_m|", r, f"allowed range is [{0.5 * field.r_ref_m:g}, inf) for {field.name} "
                              "(the series is meaningless deep inside the body)")
    return x, y, z


def _evaluate(field: GravityField, r_m, degree) -> tuple[float, float, float, float]:
    field = _as_field(field)
    N = _check_int_degree(degree, field.n_max, field.file_name)
    N = field.n_max if N is None else N
    x, y, z = _check_position(r_m, field)
    if N <= _SCALAR_MAX_DEGREE:
        return _sh_scalar(_coeff_rows_cached(field, N), _tables(N), field.gm_m3ps2, field.r_ref_m, N, x, y, z)
    return _sh_numpy(field.C[: N + 1, : N + 1], field.S[: N + 1, : N + 1], field.gm_m3ps2, field.r_ref_m,
                     N, x, y, z)


@lru_cache(maxsize=32)
def _coeff_rows_cached(field: GravityField, N: int):
    return _coeff_rows(field.C, field.S, N)


def gravitation_pf(field: GravityField | str, r_m, degree: int | None = None) -> np.ndarray:
    """Gravitational (mass-attraction) acceleration in the field's own frame.

    ``g = grad V`` with ``V`` the spherical-harmonic series (module
    docstring; Heiskanen & Moritz 1967 ch. 1-2) truncated to ``degree``, evaluated by the Holmes &
    Featherstone (2002) u^m-factored forward-column recursion; see the module
    docstring for the formulas.  Stable at and near the poles.

    Parameters
    ----------
    field : GravityField or str
        A field or a key for :func:`load_field`.
    r_m : (3,) array_like
        Position in the field's frame (Mars: body-fixed = ``m``; lunar
        fields: principal axes), metres, ``|r| >= R_ref / 2``.
    degree : int, optional
        Degree and order, ``0 <= degree <= field.n_max``; default ``n_max``.

    Returns
    -------
    (3,) ndarray
        m/s^2 in the field's frame.
    """
    _, gx, gy, gz = _evaluate(field, r_m, degree)
    return np.array([gx, gy, gz])


def potential_pf(field: GravityField | str, r_m, degree: int | None = None) -> float:
    """Gravitational potential ``V`` (m^2/s^2, positive, ``g = grad V``) in the field's frame.

    ``V = GM/r sum_n (R/r)^n sum_m Pbar_nm (C cos + S sin)``; arguments as
    :func:`gravitation_pf`.
    """
    return _evaluate(field, r_m, degree)[0]


def centrifugal_pf(body: Body, r_m, spin_axis=(0.0, 0.0, 1.0)) -> np.ndarray:
    """Centrifugal acceleration ``-w x (w x r)`` (m/s^2) for ``w = omega * spin_axis``.

    ``omega = body.omega_radps``; with the default axis this is
    ``omega^2 (x, y, 0)`` in the planet-fixed frame.
    """
    w = body.omega_radps * np.asarray(spin_axis, dtype=float)
    r = np.asarray(r_m, dtype=float)
    return -np.cross(w, np.cross(w, r))


def gravity_pf(body: Body, field: GravityField | str, r_m, degree: int | None = None) -> np.ndarray:
    """Gravity (gravitation + centrifugal) in the field's own frame, m/s^2.

    The spin axis is the ``z`` axis of the sains frame ``m``, i.e.
    ``mat_mf.T @ [0, 0, 1]`` in the field's frame (for GMM-3 the field's z).
    """
    field = _as_field(field)
    axis = field.mat_mf.T @ np.array([0.0, 0.0, 1.0])
    return gravitation_pf(field, r_m, degree) + centrifugal_pf(body, r_m, axis)


def gravitation_m(field: GravityField | str, r_m, degree: int | None = None) -> np.ndarray:
    """Gravitational acceleration in the sains planet-fixed frame ``m`` (m/s^2).

    ``g_m = mat_mf @ gravitation_pf(field, mat_mf.T @ r_m)``: for the Moon
    the DE421 PA -> ME rotation (module docstring), for Mars the identity.
    """
    field = _as_field(field)
    r = np.asarray(r_m, dtype=float)
    if r.shape != (3,):
        raise SainsInputError("r_m", r_m, "must be three finite numbers (metres)")
    return field.mat_mf @ gravitation_pf(field, field.mat_mf.T @ r, degree)


def gravity_m(body: Body, field: GravityField | str, r_m, degree: int | None = None) -> np.ndarray:
    """Gravity (gravitation + centrifugal about ``z``) in the sains frame ``m`` (m/s^2)."""
    return gravitation_m(field, r_m, degree) + centrifugal_pf(body, r_m)


# =====================================================================================================
# Normal gravity
# =====================================================================================================

def _q_ratio(ep: float) -> float:
    """``e' q0'(e') / q0(e')`` of H&M eqs. 2-58 and 2-67, finite for ``e' -> 0`` (limit 3).

    Closed forms for ``e' >= 0.3``; otherwise the Maclaurin series
    ``q0 = 2 e'^3 sum_k (-1)^(k+1) k e'^(2k-2) / ((2k+1)(2k+3))`` and
    ``q0' = 6 e'^2 sum_k (-1)^(k+1) e'^(2k-2) / ((2k+1)(2k+3))`` (k >= 1),
    obtained from ``arctan x = sum (-1)^k x^(2k+1)/(2k+1)``, with the common
    powers of e' cancelled.
    """
    if ep >= 0.3:
        q0 = 0.5 * ((1.0 + 3.0 / ep**2) * math.atan(ep) - 3.0 / ep)
        q0p = 3.0 * (1.0 + 1.0 / ep**2) * (1.0 - math.atan(ep) / ep) - 1.0
        return ep * q0p / q0
    x = ep * ep
    s0 = s1 = 0.0
    xk = 1.0
    for k in range(1, 60):
        den = (2 * k + 1) * (2 * k + 3)
        sign = 1.0 if k % 2 else -1.0
        d0 = sign * 2.0 * k * xk / den
        d1 = sign * 6.0 * xk / den
        s0 += d0
        s1 += d1
        if abs(d0) < 1e-18 * abs(s0) and abs(d1) < 1e-18 * abs(s1):
            break
        xk *= x
    return s1 / s0


def normal_gravity_equator_pole(body: Body) -> tuple[float, float]:
    """Normal gravity ``(gamma_e, gamma_p)`` (m/s^2) at the equator and pole of the level ellipsoid.

    H&M 1967 eqs. 2-73 and 2-74::

        gamma_e = GM/(a b) (1 - m - (m/6) e' q0'/q0)
        gamma_p = GM/a^2   (1 + (m/3) e' q0'/q0),   m = omega^2 a^2 b / GM  (eq. 2-70)

    with ``e' = sqrt(a^2 - b^2)/b`` and ``q0``, ``q0'`` of eqs. 2-58, 2-67.
    For a sphere (``a = b``, the Moon) the series limit ``e' q0'/q0 -> 3``
    gives ``gamma_e = GM/a^2 (1 - 3m/2)``, ``gamma_p = GM/a^2 (1 + m)``.
    """
    a, b, gm, w = body.a_m, body.b_m, body.gm_m3ps2, body.omega_radps
    if not (a > 0.0 and 0.0 < b <= a and gm > 0.0):
        raise SainsInputError("body ellipsoid", (a, b), "need a >= b > 0 and GM > 0")
    ep = math.sqrt(max(a * a - b * b, 0.0)) / b
    m = w * w * a * a * b / gm
    ratio = _q_ratio(ep)
    gamma_e = gm / (a * b) * (1.0 - m - m / 6.0 * ratio)
    gamma_p = gm / (a * a) * (1.0 + m / 3.0 * ratio)
    return gamma_e, gamma_p


def _check_lat(lat_rad):
    lat = np.asarray(lat_rad, dtype=float)
    if not np.all(np.isfinite(lat)) or np.any(np.abs(lat) > 0.5 * math.pi):
        raise SainsInputError("lat_rad", lat_rad, f"allowed range is [{-0.5 * math.pi:g}, {0.5 * math.pi:g}]")
    return lat


def normal_gravity(body: Body, lat_rad, h_m=0.0):
    """Magnitude of normal gravity (m/s^2) at planetodetic latitude and ellipsoidal height.

    Somigliana's closed form on the ellipsoid (H&M 1967 eq. 2-78)::

        gamma = (a gamma_e cos^2 phi + b gamma_p sin^2 phi) / sqrt(a^2 cos^2 phi + b^2 sin^2 phi)

    and the second-order height correction (H&M eq. 2-124)::

        gamma_h = gamma [1 - 2/a (1 + f + m - 2 f sin^2 phi) h + 3 h^2 / a^2]

    ``gamma_e``, ``gamma_p`` from :func:`normal_gravity_equator_pole`.  For
    the Moon (``a = b``) the e' -> 0 limit of ``q0`` and ``q0'`` is taken from
    their series, so the formula is finite and ``gamma`` is
    ``gamma_e cos^2 phi + gamma_p sin^2 phi`` on the sphere.  Accepts scalars
    or arrays; returns a float for scalar input.
    """
    lat = _check_lat(lat_rad)
    h = np.asarray(h_m, dtype=float)
    if not np.all(np.isfinite(h)) or np.any(h <= -0.5 * body.a_m):
        raise SainsInputError("h_m", h_m, f"allowed range is ({-0.5 * body.a_m:g}, inf)")
    a, b = body.a_m, body.b_m
    gamma_e, gamma_p = normal_gravity_equator_pole(body)
    s2 = np.sin(lat) ** 2
    c2 = np.cos(lat) ** 2
    gamma0 = (a * gamma_e * c2 + b * gamma_p * s2) / np.sqrt(a * a * c2 + b * b * s2)
    f = body.flattening
    m = body.omega_radps**2 * a * a * b / body.gm_m3ps2
    out = gamma0 * (1.0 - 2.0 / a * (1.0 + f + m - 2.0 * f * s2) * h + 3.0 * h * h / (a * a))
    return float(out) if out.ndim == 0 else out


# =====================================================================================================
# The navigation-facing model
# =====================================================================================================

class GravityModel:
    """Gravity of one body from one field at one degree, for the navigation blocks.

    Parameters
    ----------
    body : Body
    field : str or GravityField
        A key of :func:`load_field` (``'gmm3'``, ``'grgm1200l'``,
        ``'lp165p'``), a path, a loaded :class:`GravityField`, or
        ``'normal'`` for the Somigliana normal gravity of the body's
        ellipsoid (the paper's simple model: gravity along the ellipsoid
        normal).
    degree : int, optional
        Degree and order of the expansion, default the field's maximum.
        Must be None for ``'normal'``.

    Notes
    -----
    ``gravitation_*`` is mass attraction only (the paper's eq. 16 adds the
    centrifugal term separately); ``gravity_*`` includes the centrifugal
    acceleration about the sains planet-fixed ``z`` axis.  All positions and
    vectors are in the sains planet-fixed frame ``m`` (``IAU_MARS`` /
    ``IAU_MOON``); lunar PA fields are rotated with the DE421 PA -> ME
    rotation.  Immutable after construction.  At degree <=
    ``_SCALAR_MAX_DEGREE`` a pure-Python kernel is used (about 15 us per call
    at degree 5; ~0.25 ms at degree 80, ~0.55 ms at 165).
    """

    __slots__ = ("body", "field", "degree", "_normal", "_rows", "_tab", "_mf", "_fm", "_w2",
                 "_gamma_ep", "_hcoef")

    def __init__(self, body: Body, field: str | GravityField | os.PathLike = "normal", degree: int | None = None):
        if not isinstance(body, Body):
            raise SainsInputError("body", body, "must be a sains.bodies.Body (see get_body)")
        self.body = body
        self._w2 = body.omega_radps**2
        is_normal = isinstance(field, str) and field.strip().lower() == "normal"
        self._normal = is_normal
        if is_normal:
            if degree is not None:
                raise SainsInputError("degree", degree, "must be None for the 'normal' field "
                                      "(Somigliana normal gravity has no degree)")
            self.field = None
            self.degree = None
            self._gamma_ep = normal_gravity_equator_pole(body)
            self._rows = self._tab = self._mf = self._fm = None
            f = body.flattening
            m = self._w2 * body.a_m**2 * body.b_m / body.gm_m3ps2
            self._hcoef = (1.0 + f + m, f)
            return
        fld = _as_field(field)
        if fld.body is not None and fld.body != body.name:
            raise SainsInputError("field", fld.name, f"is a {fld.body} field; body is {body.name}")
        d = _check_int_degree(degree, fld.n_max, fld.file_name)
        d = fld.n_max if d is None else d
        self.field = fld
        self.degree = d
        self._gamma_ep = None
        self._hcoef = None
        self._tab = _tables(d)
        self._rows = _coeff_rows(fld.C, fld.S, d) if d <= _SCALAR_MAX_DEGREE else None
        mf = fld.mat_mf
        self._mf = None if np.array_equal(mf, np.eye(3)) else tuple(tuple(float(v) for v in row) for row in mf)
        self._fm = None if self._mf is None else tuple(zip(*self._mf))

    # --- kernels ---------------------------------------------------------------------------------
    def _sh_m(self, x: float, y: float, z: float) -> tuple[float, float, float]:
        """Gravitation in m for a position in m (scalars)."""
        fm = self._fm
        if fm is not None:  # m -> field frame
            x, y, z = (fm[0][0] * x + fm[0][1] * y + fm[0][2] * z,
                       fm[1][0] * x + fm[1][1] * y + fm[1][2] * z,
                       fm[2][0] * x + fm[2][1] * y + fm[2][2] * z)
        fld, d = self.field, self.degree
        if self._rows is not None:
            _, gx, gy, gz = _sh_scalar(self._rows, self._tab, fld.gm_m3ps2, fld.r_ref_m, d, x, y, z)
        else:
            _, gx, gy, gz = _sh_numpy(fld.C[: d + 1, : d + 1], fld.S[: d + 1, : d + 1], fld.gm_m3ps2,
                                      fld.r_ref_m, d, x, y, z)
        mf = self._mf
        if mf is not None:  # field frame -> m
            gx, gy, gz = (mf[0][0] * gx + mf[0][1] * gy + mf[0][2] * gz,
                          mf[1][0] * gx + mf[1][1] * gy + mf[1][2] * gz,
                          mf[2][0] * gx + mf[2][1] * gy + mf[2][2] * gz)
        return gx, gy, gz

    def _geodetic(self, lat_rad, lon_rad, h_m):
        return check_geodetic(self.body, lat_rad, lon_rad, h_m)

    def _normal_up(self, lat: float, h: float) -> float:
        a, b = self.body.a_m, self.body.b_m
        ge, gp = self._gamma_ep
        s2 = math.sin(lat) ** 2
        c2 = 1.0 - s2
        g0 = (a * ge * c2 + b * gp * s2) / math.sqrt(a * a * c2 + b * b * s2)
        k1, f = self._hcoef
        return g0 * (1.0 - 2.0 / a * (k1 - 2.0 * f * s2) * h + 3.0 * h * h / (a * a))

    def _enu(self, lat, lon, h, with_centrifugal: bool) -> np.ndarray:
        return np.array(self._enu_floats(lat, lon, h, with_centrifugal))

    def _enu_floats(self, lat, lon, h, with_centrifugal: bool) -> tuple[float, float, float]:
        """:meth:`_enu` as Python floats, for a checked point (the filter's gravity gradient)."""
        sl, cl = math.sin(lat), math.cos(lat)
        so, co = math.sin(lon), math.cos(lon)
        body = self.body
        e2 = body.e2
        r_p = body.a_m / math.sqrt(1.0 - e2 * sl * sl)
        x = (r_p + h) * cl * co
        y = (r_p + h) * cl * so
        z = (r_p * (1.0 - e2) + h) * sl
        if self._normal:
            gamma = self._normal_up(lat, h)
            if with_centrifugal:
                return 0.0, 0.0, -gamma
            # gravitation = gravity - centrifugal; centrifugal = w^2 (x, y, 0) in m.
            cx, cy = self._w2 * x, self._w2 * y
            ge = -(-so * cx + co * cy)
            gn = -(-sl * co * cx - sl * so * cy)
            gu = -gamma - (cl * co * cx + cl * so * cy)
            return ge, gn, gu
        gx, gy, gz = self._sh_m(x, y, z)
        if with_centrifugal:
            gx += self._w2 * x
            gy += self._w2 * y
        return (-so * gx + co * gy,
                -sl * co * gx - sl * so * gy + cl * gz,
                cl * co * gx + cl * so * gy + sl * gz)

    # --- public ----------------------------------------------------------------------------------
    def gravitation_l(self, lat_rad: float, lon_rad: float, h_m: float) -> np.ndarray:
        """Mass attraction (m/s^2) in east-north-up at a planetodetic point."""
        return self._enu(*self._geodetic(lat_rad, lon_rad, h_m), False)

    def gravity_l(self, lat_rad: float, lon_rad: float, h_m: float) -> np.ndarray:
        """Gravity = gravitation + centrifugal (m/s^2) in east-north-up (normal: ``[0, 0, -gamma]``)."""
        return self._enu(*self._geodetic(lat_rad, lon_rad, h_m), True)

    def _check_r(self, r_m) -> np.ndarray:
        r = np.asarray(r_m, dtype=float)
        if r.shape != (3,) or not np.all(np.isfinite(r)):
            raise SainsInputError("r_m", r_m, "must be three finite numbers (metres)")
        return r

    def gravitation_pf(self, r_m) -> np.ndarray:
        """Mass attraction (m/s^2) in the sains planet-fixed frame ``m`` at ``r_m`` (m, frame ``m``)."""
        r = self._check_r(r_m)
        if self._normal:
            return self.gravity_pf(r) - centrifugal_pf(self.body, r)
        return np.array(self._pf_floats(float(r[0]), float(r[1]), float(r[2])))

    def _pf_floats(self, x: float, y: float, z: float) -> tuple[float, float, float]:
        """:meth:`gravitation_pf` of a spherical-harmonic field at a finite point, in Python floats (for
        callers that hold a checked point: :class:`sains.gravity_cache.CachedGravity`)."""
        if math.sqrt(x * x + y * y + z * z) < 0.5 * self.field.r_ref_m:
            _check_position((x, y, z), self.field)  # refused: the series is meaningless deep inside the body
        return self._sh_m(x, y, z)

    def gravity_pf(self, r_m) -> np.ndarray:
        """Gravity = gravitation + centrifugal (m/s^2) in the sains frame ``m`` at ``r_m`` (frame ``m``)."""
        r = self._check_r(r_m)
        if self._normal:
            lat, lon, h = pf_to_geodetic(self.body, r)
            return mat_lm(lat, lon).T @ np.array([0.0, 0.0, -self._normal_up(lat, h)])
        return self.gravitation_pf(r) + centrifugal_pf(self.body, r)

    def deflection(self, lat_rad: float, lon_rad: float, h_m: float) -> tuple[float, float]:
        """``(xi_north_arcsec, eta_east_arcsec)``; see :func:`deflection_of_vertical`."""
        lat, lon, h = self._geodetic(lat_rad, lon_rad, h_m)
        if self._normal:
            return 0.0, 0.0
        g_l = self._enu(lat, lon, h, True)
        up_l = -g_l / math.sqrt(float(g_l @ g_l))
        up_m = mat_lm(lat, lon).T @ up_l
        lat_astro = math.atan2(up_m[2], math.hypot(up_m[0], up_m[1]))
        lon_astro = math.atan2(up_m[1], up_m[0])
        dlon = math.remainder(lon_astro - lon, 2.0 * math.pi)
        return (lat_astro - lat) / ARCSEC, dlon * math.cos(lat) / ARCSEC

    def describe(self) -> dict:
        """A JSON-ready record: field, degree, source and constants."""
        if self._normal:
            ge, gp = self._gamma_ep
            return {"field": "normal", "degree": None, "body": self.body.name,
                    "source": "Somigliana normal gravity, Heiskanen & Moritz 1967 eqs. 2-73, 2-74, 2-78, 2-124",
                    "gm_m3ps2": self.body.gm_m3ps2, "a_m": self.body.a_m, "b_m": self.body.b_m,
                    "omega_radps": self.body.omega_radps, "gamma_e_mps2": ge, "gamma_p_mps2": gp}
        fld = self.field
        return {"field": fld.name, "degree": self.degree, "body": self.body.name, "source": fld.source,
                "gm_m3ps2": fld.gm_m3ps2, "r_ref_m": fld.r_ref_m, "frame": fld.frame,
                "pa_to_me": fld.pa_to_me, "file_sha256": fld.file_sha256,
                "omega_radps": self.body.omega_radps}


def check_geodetic(body: Body, lat_rad, lon_rad, h_m) -> tuple[float, float, float]:
    """A checked planetodetic point: |lat| <= 90 deg, finite longitude, height above -a/2."""
    lat = check_range("lat_rad", lat_rad, -0.5 * math.pi, 0.5 * math.pi)
    lon = check_finite("lon_rad", lon_rad)
    h = check_finite("h_m", h_m)
    if h <= -0.5 * body.a_m:
        raise SainsInputError("h_m", h_m, f"allowed range is ({-0.5 * body.a_m:g}, inf)")
    return lat, lon, h


def deflection_of_vertical(body: Body, field, lat_rad: float, lon_rad: float, h_m: float,
                           degree: int | None = None) -> tuple[float, float]:
    """Deflection of the vertical ``(xi_north_arcsec, eta_east_arcsec)``.

    The astronomic zenith is ``up = -g/|g|`` with ``g`` the gravity
    (gravitation + centrifugal) in the sains frame ``m``; its astronomic
    latitude and longitude are ``Phi = atan2(up_z, hypot(up_x, up_y))``,
    ``Lambda = atan2(up_y, up_x)``, and (the standard astronomic-geodetic
    definition, e.g. Heiskanen & Moritz 1967, Physical Geodesy, ch. 2 and 5)::

        xi  = Phi - phi                  (positive: zenith tilted north of the normal)
        eta = (Lambda - lambda) cos(phi) (positive: tilted east)

    To first order ``xi = up_N``, ``eta = up_E`` in ENU.  At exactly
    ``|phi| = 90 deg`` astronomic longitude is meaningless and ``eta`` is 0.

    Parameters
    ----------
    body : Body
    field : str or GravityField
        As :class:`GravityModel` (``'normal'`` gives ``(0, 0)``).
    lat_rad, lon_rad, h_m : float
        Planetodetic latitude, east longitude, ellipsoidal height.
    degree : int, optional
    """
    return GravityModel(body, field, degree).deflection(lat_rad, lon_rad, h_m)


def gravity_at(body: Body, lat_rad: float, lon_rad: float, h_m: float, degree: int | None,
               field=None) -> dict:
    """Gravity at a planetodetic point as a JSON-ready record (what ``sains gravity`` prints).

    Parameters
    ----------
    body : Body
    lat_rad, lon_rad, h_m : float
    degree : int or None
        None = the field's maximum (and required for ``'normal'``).
    field : str or GravityField, optional
        Default ``body.default_gravity``.

    Returns
    -------
    dict
        ``gravity_l_mps2``, ``gravitation_l_mps2`` (ENU lists),
        ``magnitude_mps2``, ``deflection_north_arcsec``,
        ``deflection_east_arcsec``, ``field``, ``degree``, ``r_ref_m``,
        ``gm_m3ps2``, ``source``, ``body``, and the input point.
    """
    model = GravityModel(body, body.default_gravity if field is None else field, degree)
    g_l = model.gravity_l(lat_rad, lon_rad, h_m)
    gr_l = model.gravitation_l(lat_rad, lon_rad, h_m)
    xi, eta = model.deflection(lat_rad, lon_rad, h_m)
    info = model.describe()
    return {
        "body": body.name, "lat_rad": float(lat_rad), "lon_rad": float(lon_rad), "h_m": float(h_m),
        "gravity_l_mps2": [float(v) for v in g_l],
        "gravitation_l_mps2": [float(v) for v in gr_l],
        "magnitude_mps2": float(np.sqrt(g_l @ g_l)),
        "deflection_north_arcsec": float(xi), "deflection_east_arcsec": float(eta),
        "field": info["field"], "degree": info["degree"],
        "r_ref_m": info.get("r_ref_m", body.a_m), "gm_m3ps2": info["gm_m3ps2"],
        "source": info["source"],
    }
