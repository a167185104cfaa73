"""The SAINS extended Kalman filter, error-state (multiplicative quaternion) form.

State (the paper's eq. 12, extended).  The nominal state is the navigation
state (lat, lon, h, ENU velocity, ``q_lc``) and 44 model parameters: the
paper's 36 instrument errors, 6 errors of the filter's own models of the
world, the odometer's scale-factor error and the turntable's home-angle error.
The filter's error state has 53 components, in this order:

====  ==========  ===================================================
idx   name        meaning (true minus estimate)
====  ==========  ===================================================
0-2   pos         d lat (rad), d lon (rad), d h (m)
3-5   vel         ENU velocity error (m/s)
6-8   att         attitude error dtheta (rad), ``mat_lc_true = (I + [dtheta x]) mat_lc``
9-11  ba          accelerometer bias (m/s^2)
12-14 bg          gyro bias (rad/s)
15-17 bs          star-camera bias (unit-vector components)
18-20 xa          accelerometer scale-factor errors
21-23 xg          gyro scale-factor errors
24-26 xs          star-camera scale-factor errors
27-32 na          accelerometer non-orthogonality [xy, xz, yx, yz, zx, zy] (rad)
33-38 ng          gyro non-orthogonality (rad)
39-44 ns          star-camera non-orthogonality (rad)
45-46 dfl         deflection of the vertical the filter's gravity field omits,
                  [xi north, eta east] (rad; truth minus the filter's field)
47    dgu         vertical gravity disturbance the field omits: true minus filter
                  up component of the gravity vector (m/s^2)
48-50 rot         rotation of the true planet-fixed frame from the filter's
                  (rotation model, time tags), ``s_m_true = s_m + rot x s_m`` (rad)
51    odo         odometer scale-factor error (the speed reads ``1 + odo`` of the
                  true speed, besides its slip; a random constant, eq. 23)
52    tt          turntable home-angle error: at home the case is turned by ``tt``
                  about its z axis from the rover body (rad; a random constant)
====  ==========  ===================================================

They are consider states (:data:`CONSIDER`): carried in the covariance,
never estimated.  The two deflection states are what the stars and
accelerometers cannot tell from a position error for a stationary vehicle
(they act as a horizontal accelerometer bias ``g * deflection``), and the
vertical disturbance acts as a vertical accelerometer bias; their prior
sigmas are the RMS of the omitted degrees of the field.  The rotation states
carry the rotation-model difference and the star-camera time-tag bias (a
rotation about the spin axis of ``omega * dt``).  With zero prior sigma (the
paper's assumption that the filter's models are the world's) their rows of P
stay zero and change nothing.

Propagation integrates eqs. (13)-(22) with :class:`~sains.ins.Mechanization`
and propagates the covariance with the linearised error dynamics
``d(dx)/dt = F dx + w`` (:func:`error_jacobian`), ``Phi = I + F dt + (F dt)^2/2``,
at ``cov_dt_s`` (default 1 s; see ``tests/test_ekf.py`` for the test that this
equals 0.1 s propagation) and always up to each measurement.  The instrument
errors are random constants (eq. 23) with a small process noise that only keeps
their gains from vanishing.  Updates: stars through eq. (9) with the almanac's
``s_m``; altitude (eq. 10); speed (eq. 11) when moving and a zero-velocity
update when the odometer reports the wheels still.  Each update is Joseph-form,
the covariance is kept symmetric, and every measurement passes a chi-square
innovation gate; rejections are counted.  The correction is injected with
:func:`inject` (exact along the position direction the stars cannot see) and the
covariance is then re-expressed about the moved estimate (:func:`reset_rows`).
"""

from __future__ import annotations

import ctypes
import math
from dataclasses import asdict, dataclass, fields

import numpy as np

from . import native
from .attitude import quat_conj, quat_mult, quat_normalize, quat_to_mat, quat_to_rotvec, rotvec_to_quat
from .bodies import Body
from .chi2 import chi2_quantile
from .constants import ARCSEC
from .gravity import GravityModel, check_geodetic
from .geodesy import cross_rows, dot3_rows, geodetic_to_pf, mat3_rows, mat_lm, radii_of_curvature, skew
from .ins import Mechanization, NavState
from .instruments import nonorthogonality_jacobian, nonorthogonality_matrix

__all__ = ["N_ERR", "IDX", "FilterConfig", "SainsEkf", "error_jacobian", "star_prediction",
           "mat_lm_partials", "inject", "difference", "reset_rows", "SENSOR_NAMES", "MIN_STAR_SIGMA_RAD",
           "TURN_RATE_RADPS",
           "MIN_ALTIMETER_SIGMA_M", "MIN_SPEED_SIGMA_MPS", "COUNTERS", "FORWARD_AXIS_C", "odometer_slip_model",
           "body_velocity_prediction"]

N_ERR = 53
IDX = {
    "pos": slice(0, 3), "vel": slice(3, 6), "att": slice(6, 9),
    "ba": slice(9, 12), "bg": slice(12, 15), "bs": slice(15, 18),
    "xa": slice(18, 21), "xg": slice(21, 24), "xs": slice(24, 27),
    "na": slice(27, 33), "ng": slice(33, 39), "ns": slice(39, 45),
    "dfl": slice(45, 47), "dgu": slice(47, 48), "rot": slice(48, 51), "odo": slice(51, 52),
    "tt": slice(52, 53),
}
#: the 44 model parameters, in error-state order (indices 9..52)
SENSOR_NAMES = ("ba", "bg", "bs", "xa", "xg", "xs", "na", "ng", "ns", "dfl", "dgu", "rot", "odo", "tt")
N_SENS = N_ERR - 9
#: the model states (deflection, vertical disturbance, frame rotation) are *consider* states
#: (Schmidt-Kalman): their covariance and correlations are propagated and updated, so every
#: sigma includes them, but their estimates stay zero.  For a vehicle at rest they cannot be
#: told from a position error, and estimating them let the start-up transient alias into them:
#: measured, 316" of east deflection "estimated" against a 96" prior at a lunar site (-21.3 N,
#: 104.2 E), the east error then 4 sigma.
CONSIDER = np.r_[IDX["dfl"], IDX["dgu"], IDX["rot"]]
_S = {k: slice(IDX[k].start - 9, IDX[k].stop - 9) for k in SENSOR_NAMES}


@dataclass(frozen=True)
class FilterConfig:
    """Noise, initial uncertainty and tuning of the filter (SI units).

    The fields are the EKF block's parameters of the same names
    (:mod:`sains.blocks.ekf`), where their defaults, ranges and units are
    declared; this class has no defaults of its own.
    """

    # process noise (root PSD)
    accel_noise_mps2_per_rthz: float
    gyro_noise_radps_per_rthz: float
    # initial 1-sigma of the instrument errors (eq. 25)
    accel_bias_sigma_mps2: float
    accel_scale_sigma: float
    accel_nonorth_sigma_rad: float
    gyro_bias_sigma_radps: float
    gyro_scale_sigma: float
    gyro_nonorth_sigma_rad: float
    star_bias_sigma: float
    star_scale_sigma: float
    star_nonorth_sigma_rad: float
    # initial 1-sigma of the navigation state
    init_sigma_north_m: float
    init_sigma_east_m: float
    init_sigma_up_m: float
    init_sigma_v_mps: float
    init_sigma_tilt_rad: float
    init_sigma_heading_rad: float
    # measurement noise
    star_noise_sigma_rad: float
    star_almanac_error_sigma_rad: float
    altimeter_sigma_m: float
    odometer_sigma_mps: float
    zupt_sigma_mps: float
    # tuning
    speed_update_min_mps: float
    gate_probability: float
    cov_dt_s: float
    instrument_q_fraction_per_s: float
    # the filter's knowledge of its own models (zero: its models are the world's)
    deflection_sigma_rad: float
    gravity_disturbance_sigma_mps2: float
    pf_rotation_sigma_rad: float
    time_tag_bias_sigma_s: float
    time_tag_jitter_sigma_s: float
    catalogue_sigma_rad: float
    # a turning case: coning/sculling in the mechanization, star smear over the exposure
    motion_corrections: bool
    star_exposure_s: float
    # the odometer's scale-factor error (a state) and slip (its mean removed, the rest white in R),
    # as fractions of the speed
    odometer_scale_sigma: float
    odometer_slip_sigma: float
    # the odometer update: the body-frame velocity (forward speed and the non-holonomic constraints)
    odometer_body_update: bool
    nonholonomic_sigma_mps: float
    # the turntable's home-angle error (a state): the case turned about z from the rover body
    turntable_home_error_sigma_rad: float

    @classmethod
    def from_values(cls, get) -> "FilterConfig":
        """Build from ``get(name)`` (a block's ``param``, or a dict's ``__getitem__``)."""
        return cls(**{f.name: (bool(get(f.name)) if f.type == "bool" else float(get(f.name))) for f in fields(cls)})

    def as_dict(self) -> dict:
        return asdict(self)


#: Smallest measurement 1-sigma the filter uses, so that a noise-free sensor still gives an
#: invertible innovation covariance (far below any real sensor's noise).
MIN_STAR_SIGMA_RAD = 1e-6 * ARCSEC
MIN_ALTIMETER_SIGMA_M = 1e-3
MIN_SPEED_SIGMA_MPS = 1e-4


#: the filter's measurement counters (``SainsEkf.counts``; the EKF block's ``n_<name>`` outputs)
COUNTERS = ("star_accepted", "star_rejected", "star_invalid", "alt_accepted", "alt_rejected", "zupt_accepted",
            "zupt_rejected", "speed_accepted", "speed_rejected", "invalid_input", "star_skipped_moving")

#: the rover's forward axis in the case frame (sains.traverse: the case y axis follows the path)
FORWARD_AXIS_C = 1


def odometer_slip_model(slip_sigma: float) -> tuple[float, float]:
    """The filter's model of the odometer's slip: ``(mean over-read, variance per speed^2)``.  The
    slip over-reads by ``|N(0, slip_sigma)|`` of the speed at each sample
    (:mod:`sains.blocks.odometer`): mean ``slip sqrt(2/pi)`` (removed from the prediction), variance
    ``slip^2 (1 - 2/pi)`` (white, in R).  The scale-factor error is the state ``odo``."""
    return slip_sigma * math.sqrt(2.0 / math.pi), slip_sigma ** 2 * (1.0 - 2.0 / math.pi)


def body_velocity_prediction(nav: NavState, sens: np.ndarray, slip_mean: float = 0.0
                             ) -> tuple[np.ndarray, np.ndarray]:
    """The odometer's body-frame velocity predicted from ``nav`` and ``sens`` and its Jacobian
    (3 x N_ERR).  The case-frame velocity ``v_c = mat_lc^T v_l`` is turned into the rover body by
    the turntable's home-angle error ``tt`` about the case z axis, ``v_b = Rz(tt) v_c``, and its
    forward component is read as ``1 + odo + slip_mean`` of it.  ``d v_b = Rz mat_lc^T dv +
    Rz mat_lc^T [v_l x] dtheta + [z x] v_b d tt`` (``mat_lc_true = (I + [dtheta x]) mat_lc``; the
    position enters only through the level frame, ~|v|/R, omitted), and ``v_b,forward`` for the
    scale-factor error."""
    c_cl = quat_to_mat(nav.q_lc).T
    alpha = float(sens[_S["tt"]][0])
    if alpha:
        ca, sa = math.cos(alpha), math.sin(alpha)
        c_cl = np.array([[ca, -sa, 0.0], [sa, ca, 0.0], [0.0, 0.0, 1.0]]) @ c_cl  # body from level
    v = np.asarray(nav.v_l_mps, dtype=float)
    v_b = c_cl @ v
    scale = np.ones(3)
    scale[FORWARD_AXIS_C] = 1.0 + float(sens[_S["odo"]][0]) + slip_mean
    H = np.zeros((3, N_ERR))
    H[:, 3:6] = c_cl * scale[:, None]
    H[:, 6:9] = (c_cl @ skew(v)) * scale[:, None]
    H[FORWARD_AXIS_C, IDX["odo"].start] = v_b[FORWARD_AXIS_C]
    H[:, IDX["tt"].start] = scale * np.array([-v_b[1], v_b[0], 0.0])  # [z x] v_b
    return scale * v_b, H


def mat_lm_partials(lat_rad: float, lon_rad: float) -> tuple[np.ndarray, np.ndarray]:
    """``d mat_lm / d lat`` and ``d mat_lm / d lon``."""
    sl, cl = math.sin(lat_rad), math.cos(lat_rad)
    so, co = math.sin(lon_rad), math.cos(lon_rad)
    d_lat = np.array([[0.0, 0.0, 0.0], [-cl * co, -cl * so, -sl], [-sl * co, -sl * so, cl]])
    d_lon = np.array([[-co, -so, 0.0], [sl * so, -sl * co, 0.0], [-cl * so, cl * co, 0.0]])
    return d_lat, d_lon


def _left_jacobian(phi: np.ndarray) -> np.ndarray:
    """The left Jacobian of SO(3): ``exp(phi + d) = exp(J_l(phi) d) exp(phi)`` to first order.

    ``J_l = I + a [phi x] + b [phi x]^2`` with ``a = (1 - cos t) / t^2``, ``b = (t - sin t) / t^3``
    (``1/2`` and ``1/6`` below 1e-6 rad) and ``[phi x]^2 = phi phi^T - t^2 I``, in floats."""
    x, y, z = np.asarray(phi, dtype=float).tolist()
    t2 = x * x + y * y + z * z
    th = math.sqrt(t2)
    if th < 1e-6:
        a, b = 0.5, 1.0 / 6.0
    else:
        a, b = (1.0 - math.cos(th)) / t2, (th - math.sin(th)) / (t2 * th)
    return np.array([[1.0 + b * (x * x - t2), -a * z + b * x * y, a * y + b * x * z],
                     [a * z + b * x * y, 1.0 + b * (y * y - t2), -a * x + b * y * z],
                     [-a * y + b * x * z, a * x + b * y * z, 1.0 + b * (z * z - t2)]])


def reset_rows(nav0: NavState, nav1: NavState, dx: np.ndarray) -> np.ndarray:
    """Rows 6-8 (attitude) over columns 0-8 of the reset Jacobian ``J = d dx1 / d dx0`` when the
    estimate moves from ``nav0`` to ``nav1 = nav0 (+) dx``; ``J`` is the identity elsewhere.

    The error state is defined about the estimate, so moving the estimate re-expresses it:
    the planet-fixed attitude error ``phi_m = mat_lm^T dtheta + Psi dr`` carries over
    (``phi_m1 = J_l(dphi) (phi_m0 - dphi)``), while ``mat_lm`` and ``Psi`` are those of the new
    position.  Hence ``d dtheta1/d dtheta0 = mat_lm1 J_l mat_lm0^T`` and
    ``d dtheta1 / d dr0 = mat_lm1 (J_l Psi0 - Psi1)``: a rotation of the attitude block by the
    position change and a position-attitude term of its size, which matter when an update
    moves the estimate by kilometres (after a 10 km start the first levelling update moves it by
    ~10 km) and are ~1e-9 for the metre-size corrections of a converged filter.
    """
    rows = np.zeros((3, 9))
    rows[:, RESET_COLUMNS] = _reset_rows(nav0.lat_rad, nav0.lon_rad, nav1.lat_rad, nav1.lon_rad,
                                         np.asarray(dx, dtype=float).tolist())
    return rows


#: the columns of :func:`reset_rows` that are not zero (position lat, lon; attitude)
RESET_COLUMNS = (0, 1, 6, 7, 8)


def _lm_rows(lat_rad: float, lon_rad: float) -> tuple:
    """:func:`sains.geodesy.mat_lm` as rows of Python floats (the same values)."""
    sl, cl = math.sin(lat_rad), math.cos(lat_rad)
    so, co = math.sin(lon_rad), math.cos(lon_rad)
    return ((-so, co, 0.0), (-sl * co, -sl * so, cl), (cl * co, cl * so, sl))


def _psi_times(lon_rad: float, d_lat: float, d_lon: float) -> tuple[float, float, float]:
    """``Psi @ (d_lat, d_lon)``, its zero terms left out.  ``Psi`` (3 x 2) is the first-order rotation of
    ``mat_lm^T`` (m components) per unit d lat and d lon, ``vee(d mat_lm^T mat_lm)``; in closed form
    ``[[sin lon, 0], [-cos lon, 0], [0, 1]]``: a change of latitude turns the level frame about its
    east axis by ``-d lat`` (``e_m = (-sin lon, cos lon, 0)``), a change of longitude about the
    planet's z axis by ``d lon``."""
    return math.sin(lon_rad) * d_lat, -math.cos(lon_rad) * d_lat, d_lon


def _mat3_vec(m, x, y, z) -> tuple[float, float, float]:
    """``m @ (x, y, z)`` for a 3 x 3 of rows of floats, each sum in column order (the order that
    sains/native/update.c transcribes; numpy's small matrix products leave theirs to BLAS)."""
    return (m[0][0] * x + m[0][1] * y + m[0][2] * z, m[1][0] * x + m[1][1] * y + m[1][2] * z,
            m[2][0] * x + m[2][1] * y + m[2][2] * z)


def _reset_rows(lat0: float, lon0: float, lat1: float, lon1: float, d: list) -> list:
    """The columns :data:`RESET_COLUMNS` of :func:`reset_rows` (3 rows of 5 floats) for the move ``d``
    (the error state as floats) from ``(lat0, lon0)`` to ``(lat1, lon1)``: every sum written out, in
    the order sains/native/update.c follows."""
    c0, c1 = _lm_rows(lat0, lon0), _lm_rows(lat1, lon1)
    # dphi = c0^T dtheta + Psi0 (d lat, d lon)
    t = (c0[0][0] * d[6] + c0[1][0] * d[7] + c0[2][0] * d[8], c0[0][1] * d[6] + c0[1][1] * d[7] + c0[2][1] * d[8],
         c0[0][2] * d[6] + c0[1][2] * d[7] + c0[2][2] * d[8])
    p = _psi_times(lon0, d[0], d[1])
    jl = _left_jacobian((t[0] + p[0], t[1] + p[1], t[2] + p[2])).tolist()
    so0, co0 = math.sin(lon0), math.cos(lon0)
    so1, co1 = math.sin(lon1), math.cos(lon1)
    # B = J_l Psi0 - Psi1, Psi = [[sin lon, 0], [-cos lon, 0], [0, 1]]
    b = [(jl[i][0] * so0 - jl[i][1] * co0 - s1, jl[i][2] - e1)
         for i, (s1, e1) in enumerate(((so1, 0.0), (-co1, 0.0), (0.0, 1.0)))]
    rows = []
    for i in range(3):
        ci = c1[i]
        cj = [ci[0] * jl[0][k] + ci[1] * jl[1][k] + ci[2] * jl[2][k] for k in range(3)]  # (c1 J_l)[i]
        rows.append([ci[0] * b[0][0] + ci[1] * b[1][0] + ci[2] * b[2][0],
                     ci[0] * b[0][1] + ci[1] * b[1][1] + ci[2] * b[2][1],
                     *(cj[0] * c0[j][0] + cj[1] * c0[j][1] + cj[2] * c0[j][2] for j in range(3))])
    return rows


def _apply_reset(P: np.ndarray, rows: list) -> np.ndarray:
    """``J P J^T`` (symmetrised) for the reset Jacobian whose rows 6-8 have the columns
    :data:`RESET_COLUMNS` ``rows`` (:func:`_reset_rows`) and are the identity's elsewhere; ``P`` is
    overwritten.  Each sum in the order of ``RESET_COLUMNS``."""
    new = [r[0] * P[0] + r[1] * P[1] + r[2] * P[6] + r[3] * P[7] + r[4] * P[8] for r in rows]
    P[6], P[7], P[8] = new
    new = [r[0] * P[:, 0] + r[1] * P[:, 1] + r[2] * P[:, 6] + r[3] * P[:, 7] + r[4] * P[:, 8] for r in rows]
    P[:, 6], P[:, 7], P[:, 8] = new
    return 0.5 * (P + P.T)


def _level_turn(lat0: float, lon0: float, lat1: float, lon1: float) -> np.ndarray:
    """The rotation vector of ``mat_lm(lat1, lon1) @ mat_lm(lat0, lon0).T`` (the old level frame to the
    new), from its factors: ``mat_lm = R1(pi/2 - lat) R3(pi/2 + lon)``, so the product is
    ``R1(pi/2 - lat1) R3(lon1 - lon0) R1(lat0 - pi/2)``; the frame rotation ``Rk(a)`` is the quaternion
    of the turn by ``-a`` about axis k."""
    s1, c1 = math.sin(0.25 * math.pi - 0.5 * lat1), math.cos(0.25 * math.pi - 0.5 * lat1)
    sz, cz = math.sin(0.5 * (lon1 - lon0)), math.cos(0.5 * (lon1 - lon0))
    s0, c0 = math.sin(0.5 * lat0 - 0.25 * math.pi), math.cos(0.5 * lat0 - 0.25 * math.pi)
    q = quat_mult((-s1, 0.0, 0.0, c1), quat_mult((0.0, 0.0, -sz, cz), (-s0, 0.0, 0.0, c0)))
    return quat_to_rotvec(q if q[3] >= 0.0 else -q)


def inject(nav: NavState, sens: np.ndarray, dx: np.ndarray) -> tuple[NavState, np.ndarray]:
    """The true state given an estimate and an error ``dx`` (true = estimate (+) dx).

    Position, velocity and the model parameters add.  The attitude error is
    ``mat_lc_true = (I + [dtheta x]) mat_lc`` to first order; exactly, ``(+)``
    turns the planet-fixed attitude ``mat_mc = mat_lm^T mat_lc`` by the rotation
    vector ``phi_m`` that is this first-order change of ``mat_mc``
    (``phi_m = mat_lm^T dtheta + vee(d mat_lm^T mat_lm)``), and then
    re-expresses it in the locally level frame of the new position.  So a
    position change with ``dtheta = -eps(dr)``, which the stars cannot see,
    leaves ``mat_mc`` exactly unchanged, at any size.  (A rotation ``dtheta``
    applied in the old level frame instead turns ``mat_mc`` at second order: a
    levelling update that moves the position by tens of kilometres, as the
    first ones after a 10 km start do, then turned the star-fixed attitude by
    several arcseconds against a 0.5" sigma, and the next star frame pulled the
    position along the direction the stars cannot see.)
    """
    return _inject(nav, sens, dx)


def _inject(nav: NavState, sens: np.ndarray, dx: np.ndarray):
    """:func:`inject`, with ``dx``'s position-attitude turn written out (sains/native/update.c
    transcribes this function)."""
    # Python floats, not numpy scalars: the scalar arithmetic downstream (mechanization, gravity)
    # is several times faster on them, with the same IEEE results
    d = dx.tolist()
    lat0, lon0 = nav.lat_rad, nav.lon_rad
    lat1, lon1 = float(lat0 + d[0]), float(lon0 + d[1])
    dth = (d[6], d[7], d[8])
    if d[0] == 0.0 and d[1] == 0.0:
        q = quat_normalize(quat_mult(rotvec_to_quat(dth), nav.q_lc))
    else:
        p = _psi_times(lon0, d[0], d[1])
        cp = _mat3_vec(_lm_rows(lat0, lon0), *p)
        phi_l = (dth[0] + cp[0], dth[1] + cp[1], dth[2] + cp[2])  # the turn of mat_mc, level axes
        rho_l = _level_turn(lat0, lon0, lat1, lon1)  # old level frame to new
        q = quat_normalize(quat_mult(rotvec_to_quat(rho_l), quat_mult(rotvec_to_quat(phi_l), nav.q_lc)))
    out = NavState(lat1, lon1, float(nav.h_m + d[2]), nav.v_l_mps + dx[3:6], q)
    return out, sens + dx[9:]


def difference(nav: NavState, sens: np.ndarray, nav_true: NavState, sens_true: np.ndarray) -> np.ndarray:
    """The error ``dx`` with ``true = estimate (+) dx``: the exact inverse of :func:`inject`."""
    dx = np.zeros(N_ERR)
    dx[0], dx[1], dx[2] = nav_true.lat_rad - nav.lat_rad, nav_true.lon_rad - nav.lon_rad, nav_true.h_m - nav.h_m
    dx[3:6] = nav_true.v_l_mps - nav.v_l_mps
    dx[9:] = np.asarray(sens_true, dtype=float) - sens
    turn = quat_mult(nav_true.q_lc, quat_conj(nav.q_lc))  # mat_lc_true mat_lc^T
    if dx[0] == 0.0 and dx[1] == 0.0:
        dx[6:9] = quat_to_rotvec(turn)
        return dx
    rho_l = _level_turn(nav.lat_rad, nav.lon_rad, nav_true.lat_rad, nav_true.lon_rad)
    phi_l = quat_to_rotvec(quat_mult(quat_conj(rotvec_to_quat(rho_l)), turn))
    dx[6:9] = phi_l - np.array(_mat3_vec(_lm_rows(nav.lat_rad, nav.lon_rad),
                                         *_psi_times(nav.lon_rad, float(dx[0]), float(dx[1]))))
    return dx


def _total_gravity_floats(body: Body, gravity, lat: float, lon: float, h: float) -> tuple[float, float, float]:
    """The filter's gravitation plus :func:`sains.ins.centrifugal_l` in ENU, in Python floats with that
    function's arithmetic (the gravity gradient's seven evaluations per Jacobian): the field's ENU
    components for a point checked once by the caller, plus ``-W_im x (W_im x r_l)`` written out
    (``W_im`` and ``r_l`` have no east component)."""
    enu = getattr(gravity, "_enu_floats", None)
    if enu is None:  # another gravity object: its public method
        ge, gn, gu = np.asarray(gravity.gravitation_l(lat, lon, h), dtype=float).tolist()
    else:
        ge, gn, gu = enu(lat, lon, h, False)
    om = body.omega_radps
    s, c = math.sin(lat), math.cos(lat)
    w1, w2 = om * c, om * s  # omega_im_l
    e2 = body.e2
    w = math.sqrt(1.0 - e2 * s * s)
    r1, r2 = -body.a_m * e2 * c * s / w, body.a_m * w + h  # r_l
    x0 = w1 * r2 - w2 * r1  # W_im x r_l = (x0, 0 * ..., ...)
    x1 = w2 * 0.0 - 0.0 * r2
    x2 = 0.0 * r1 - w1 * 0.0
    return (ge + -(w1 * x2 - w2 * x1), gn + -(w2 * x0 - 0.0 * x2), gu + -(0.0 * x1 - w1 * x0))


def error_jacobian(body: Body, gravity, nav: NavState, sens: np.ndarray, f_meas_c_mps2: np.ndarray,
                   omega_meas_c_radps: np.ndarray) -> np.ndarray:
    """``F = d(d dx/dt)/d dx`` (N_ERR x N_ERR) of the error dynamics.

    ``f_meas_c_mps2`` and ``omega_meas_c_radps`` are the raw measured specific
    force and rate (case frame) over the interval; ``sens`` the current instrument estimates.
    Derivation: position from eq. (13); velocity from eq. (16) with
    ``mat_lc_true a_true = mat_lc a + dtheta x f_l + mat_lc da``; attitude from
    ``d dtheta/dt = -w_il x dtheta + mat_lc d omega_ic_c - d w_il``; the
    gravity gradient by central differences of the filter's own model.  Only the first
    :data:`N_DYN` rows are not zero (:func:`dynamics_rows`).
    """
    F = np.zeros((N_ERR, N_ERR))
    F[:N_DYN] = dynamics_rows(body, nav, sens, f_meas_c_mps2, omega_meas_c_radps,
                              gravity_samples(body, gravity, nav))
    return F


#: the steps of the gravity gradient's central differences: latitude, longitude (rad), height (m)
GRADIENT_STEPS = (1e-7, 1e-7, 1.0)


#: the constants of the compiled gravity samples per gravity model (the model, its arrays, their addresses;
#: a few models at a time)
_GRAVITY_CONSTANTS: dict = {}
_DOUBLE21 = ctypes.c_double * 21


def gravity_samples(body: Body, gravity, nav: NavState) -> list:
    """The filter's gravity (gravitation plus centrifugal, ENU, :func:`_total_gravity_floats`) at the
    seven points of :func:`dynamics_rows`: latitude + and -, longitude + and -, height + and - the
    :data:`GRADIENT_STEPS`, and the point itself (21 floats)."""
    lat, lon, h = float(nav.lat_rad), float(nav.lon_rad), float(nav.h_m)
    e_lat, e_lon, e_h = GRADIENT_STEPS
    check_geodetic(body, lat - e_lat, lon, h - e_h)  # the points below: checked once
    check_geodetic(body, lat + e_lat, lon, h)
    kernel = native.GRAVITY_SAMPLES
    if (kernel is not None and type(gravity) is GravityModel and gravity._rows is not None
            and gravity.body is body and gravity.degree <= native.SH_MAX_DEGREE):  # compiled: the same bits
        fld = gravity.field
        cst = _GRAVITY_CONSTANTS.get(id(gravity))
        if cst is None or cst[0] is not gravity:
            if len(_GRAVITY_CONSTANTS) >= 8:
                _GRAVITY_CONSTANTS.clear()
            fm = None if gravity._fm is None else np.array(gravity._fm, dtype=float).ravel()
            mf = None if gravity._mf is None else np.array(gravity._mf, dtype=float).ravel()
            arr = np.array([body.a_m, body.e2, body.omega_radps, fld.gm_m3ps2, fld.r_ref_m, *GRADIENT_STEPS])
            addr = [None if a is None else a.ctypes.data for a in (fm, mf)]
            cst = _GRAVITY_CONSTANTS[id(gravity)] = (gravity, arr, fm, mf, arr.ctypes.data, *addr)
        out = _DOUBLE21()
        kernel(gravity._rows.flat_address, gravity.degree, cst[4], cst[5], cst[6], lat, lon, h, out)
        return list(out)
    out = []
    for x in ((lat + e_lat, lon, h), (lat - e_lat, lon, h), (lat, lon + e_lon, h), (lat, lon - e_lon, h),
              (lat, lon, h + e_h), (lat, lon, h - e_h), (lat, lon, h)):
        out.extend(_total_gravity_floats(body, gravity, *x))
    return out


def dynamics_rows(body: Body, nav: NavState, sens: np.ndarray, f_meas_c_mps2, omega_meas_c_radps,
                  g: list) -> np.ndarray:
    """The first :data:`N_DYN` rows of :func:`error_jacobian` (9 x N_ERR) from the gravity samples
    ``g`` (:func:`gravity_samples`), in Python floats with every product of small matrices written
    out in the order sains/native/propagate.c transcribes (each sum over the inner index, zeros
    included, left to right)."""
    a0, a1, a2 = np.asarray(f_meas_c_mps2, dtype=float).tolist()
    wm = tuple(np.asarray(omega_meas_c_radps, dtype=float).tolist())
    sv_ = np.asarray(sens, dtype=float).tolist()
    lat, h = float(nav.lat_rad), float(nav.h_m)
    ve, vn, vu = np.asarray(nav.v_l_mps, dtype=float).tolist()
    e2, a = body.e2, body.a_m
    sl, cl = math.sin(lat), math.cos(lat)
    tl = sl / cl
    w2 = 1.0 - e2 * sl * sl
    rm, rp = radii_of_curvature(body, lat)
    rm_d = 3.0 * a * (1.0 - e2) * e2 * sl * cl / w2 ** 2.5
    rp_d = a * e2 * sl * cl / w2 ** 1.5
    RM, RN = rm + h, rp + h
    om = body.omega_radps
    c = quat_to_mat(nav.q_lc).tolist()
    i_ba, i_xa, i_na = IDX["ba"].start - 9, IDX["xa"].start - 9, IDX["na"].start - 9
    ba, xa = sv_[i_ba:i_ba + 3], sv_[i_xa:i_xa + 3]
    xy, xz, yx, yz, zx, zy = sv_[i_na:i_na + 6]
    # a_c = a - (Y(na) + diag(xa)) a - ba, Y = [[0, xz, -xy], [-yz, 0, yx], [zy, -zx, 0]]
    ups = ((0.0 + xa[0], xz + 0.0, -xy + 0.0), (-yz + 0.0, 0.0 + xa[1], yx + 0.0), (zy + 0.0, -zx + 0.0, 0.0 + xa[2]))
    am = (a0, a1, a2)
    a_c = [am[i] - (ups[i][0] * a0 + ups[i][1] * a1 + ups[i][2] * a2) - ba[i] for i in range(3)]
    f_l = [c[i][0] * a_c[0] + c[i][1] * a_c[1] + c[i][2] * a_c[2] for i in range(3)]
    w_im = (0.0, om * math.cos(lat), om * math.sin(lat))  # omega_im_l
    w_ml = (-vn / (rm + h), ve / (rp + h), ve * math.tan(lat) / (rp + h))  # omega_ml_l
    w_il = [w_im[i] + w_ml[i] for i in range(3)]
    F = [[0.0] * N_ERR for _ in range(N_DYN)]
    # --- position (eq. 13)
    F[0][0] = -vn * rm_d / RM**2
    F[0][2] = -vn / RM**2
    F[0][4] = 1.0 / RM
    F[1][0] = ve / (RN * cl) * (tl - rp_d / RN)
    F[1][2] = -ve / (RN**2 * cl)
    F[1][3] = 1.0 / (RN * cl)
    F[2][5] = 1.0
    # --- rates and their partials
    dwim_dlat = (0.0, -om * sl, om * cl)
    dwml_dlat = (vn * rm_d / RM**2, -ve * rp_d / RN**2, ve * (1.0 / (cl * cl) / RN - tl * rp_d / RN**2))
    dwml_dh = (vn / RM**2, -ve / RN**2, -ve * tl / RN**2)
    dwml_dv = ((0.0, -1.0 / RM, 0.0), (1.0 / RN, 0.0, 0.0), (tl / RN, 0.0, 0.0))
    # --- velocity (eq. 16): [v x] (dwml_dlat + 2 dwim_dlat) and the like, the gravity gradient
    sv = ((0.0, -vu, vn), (vu, 0.0, -ve), (-vn, ve, 0.0))
    x = [dwml_dlat[i] + 2.0 * dwim_dlat[i] for i in range(3)]
    wsum = [w_ml[i] + 2.0 * w_im[i] for i in range(3)]
    sk_w = ((0.0, -wsum[2], wsum[1]), (wsum[2], 0.0, -wsum[0]), (-wsum[1], wsum[0], 0.0))
    sk_f = ((0.0, -f_l[2], f_l[1]), (f_l[2], 0.0, -f_l[0]), (-f_l[1], f_l[0], 0.0))
    sk_il = ((0.0, -w_il[2], w_il[1]), (w_il[2], 0.0, -w_il[0]), (-w_il[1], w_il[0], 0.0))
    e_lat, e_lon, e_h = GRADIENT_STEPS
    d_lat, d_lon, d_h = 2.0 * e_lat, 2.0 * e_lon, 2.0 * e_h
    for i in range(3):
        r = F[3 + i]
        s0, s1, s2 = sv[i]
        r[0] = (g[i] - g[3 + i]) / d_lat + (s0 * x[0] + s1 * x[1] + s2 * x[2])
        r[1] = (g[6 + i] - g[9 + i]) / d_lon
        r[2] = (g[12 + i] - g[15 + i]) / d_h + (s0 * dwml_dh[0] + s1 * dwml_dh[1] + s2 * dwml_dh[2])
        for j in range(3):
            r[3 + j] = -sk_w[i][j] + (s0 * dwml_dv[0][j] + s1 * dwml_dv[1][j] + s2 * dwml_dv[2][j])
            r[6 + j] = -sk_f[i][j]
        _triad_columns(r, c[i], am, IDX["ba"].start, IDX["xa"].start, IDX["na"].start)
    # omitted deflection: the horizontal gravity the filter's field lacks is g_up * [eta, xi]
    F[3][IDX["dfl"].start + 1] = g[20]
    F[4][IDX["dfl"].start] = g[20]
    F[5][IDX["dgu"].start] = 1.0
    # --- attitude (eq. 20)
    for i in range(3):
        r = F[6 + i]
        r[0] = -(dwim_dlat[i] + dwml_dlat[i])
        r[2] = -dwml_dh[i]
        for j in range(3):
            r[3 + j] = -dwml_dv[i][j]
            r[6 + j] = -sk_il[i][j]
        _triad_columns(r, c[i], wm, IDX["bg"].start, IDX["xg"].start, IDX["ng"].start)
    return np.array(F)


def _triad_columns(r: list, c_i, m, j_b: int, j_x: int, j_n: int) -> None:
    """Row ``r`` of F on one triad's bias, scale and nonorthogonality states (from ``j_b``, ``j_x``,
    ``j_n``): ``-mat_lc``, ``-mat_lc diag(m)`` and ``-mat_lc Y'(m)`` (:func:`nonorthogonality_jacobian`
    of the measured ``m``), for ``c_i`` the row of ``mat_lc``; the sums written out."""
    x, y, z = m
    nj = ((-z, y, 0.0, 0.0, 0.0, 0.0), (0.0, 0.0, z, -x, 0.0, 0.0), (0.0, 0.0, 0.0, 0.0, -y, x))
    for j in range(3):
        r[j_b + j] = -c_i[j]
        r[j_x + j] = -c_i[j] * m[j]
    n0, n1, n2 = -c_i[0], -c_i[1], -c_i[2]
    for j in range(6):
        r[j_n + j] = n0 * nj[0][j] + n1 * nj[1][j] + n2 * nj[2][j]


#: the error states with dynamics (position, velocity, attitude): ``error_jacobian`` has no
#: other non-zero rows, the model parameters (9..50) being random constants (eq. 23)
N_DYN = 9


def matmul_in_order(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """``A @ B`` with each sum over the inner index from its first term, left to right
    (``np.add.accumulate`` is sequential by definition; BLAS, which ``@`` calls, chooses its own order
    and fused multiply-adds by CPU): the order sains/native/propagate.c transcribes."""
    return np.add.accumulate(A.T[:, :, None] * B[:, None, :], axis=0)[-1]


def transition_rows(F: np.ndarray, dt_s: float) -> np.ndarray:
    """The first :data:`N_DYN` rows of ``Phi = I + F dt + (F dt)^2 / 2`` (the others are those of I).

    ``F``'s rows beyond ``N_DYN`` are zero, so ``(F dt)^2`` has rows only there:
    ``(F dt)[:9] @ (F dt)`` reduces to ``(F dt)[:9, :9] @ (F dt)[:9]`` (:func:`matmul_in_order`).
    """
    top = F[:N_DYN] * dt_s
    phi_top = top + 0.5 * matmul_in_order(top[:, :N_DYN], top[:N_DYN])
    phi_top[:, :N_DYN] += np.eye(N_DYN)
    return phi_top


def propagate_blocked(P: np.ndarray, phi_top: np.ndarray, qc_diag: np.ndarray, dt_s: float) -> np.ndarray:
    """``Phi P Phi^T + Qd`` (symmetrised) for ``Phi = [[Phi_top], [0 I]]``.

    ``Qd = (Phi diag(q) Phi^T + diag(q)) dt / 2`` (trapezoidal).  With ``M = Phi_top P``:
    the dynamic block is ``M Phi_top^T``, the cross block ``M[:, 9:]``, and the constant
    states' block is unchanged but for its noise; 9 x 51 x 51 multiplications instead of
    four 51 x 51 x 51 products.  Exact zeros and ones of the full form are skipped, which
    reorders the sums of the dot products: the change is at rounding level (measured in
    ``benchmarks/bench_kernels.py``).  The products are :func:`matmul_in_order`'s, which
    sains/native/propagate.c transcribes.
    """
    n = N_DYN
    M = matmul_in_order(phi_top, P)
    phi_q = phi_top * qc_diag  # Phi_top diag(q)
    out = P.copy()
    hdt = 0.5 * dt_s
    top_left = matmul_in_order(M, phi_top.T) + hdt * matmul_in_order(phi_q, phi_top.T)
    top_left[np.diag_indices(n)] += hdt * qc_diag[:n]
    cross = M[:, n:] + hdt * phi_q[:, n:]
    out[:n, :n] = 0.5 * (top_left + top_left.T)
    out[:n, n:] = cross
    out[n:, :n] = cross.T
    out[np.arange(n, N_ERR), np.arange(n, N_ERR)] += dt_s * qc_diag[n:]
    return out


def joseph_update(P: np.ndarray, K: np.ndarray, H: np.ndarray, R: np.ndarray, PHt: np.ndarray,
                  S: np.ndarray) -> np.ndarray:
    """The Joseph form ``(I - K H) P (I - K H)^T + K R K^T``, symmetrised, for any gain ``K``.

    Expanded with ``PHt = P H^T`` and ``S = H P H^T + R``, it is
    ``P - K PHt^T - PHt K^T + K S K^T``: valid for every ``K`` (the Schmidt gain with its
    consider rows zeroed is not the optimal one, so the short form ``(I - K H) P`` would
    not be), and ``n^2 m`` multiplications instead of two ``n^3`` products (n = 51, m <= 3).
    Its products are numpy's: the filter's updates take :func:`_joseph_in_order`, the same form with
    every sum in one order; this one is the matrix form the tests compare with.
    """
    KPHt = K @ PHt.T
    out = P - KPHt - KPHt.T + K @ (S @ K.T)
    return 0.5 * (out + out.T)


#: the most rows of an update that :func:`small_update` takes (sains/native/update.c's SMALL_M)
SMALL_UPDATE_ROWS = 3


def _small_inverse(S: list) -> list | None:
    """The inverse of an m x m (m <= 3) matrix of floats by its cofactors, written out (None when
    the determinant is zero: singular)."""
    m = len(S)
    if m == 1:
        return None if S[0][0] == 0.0 else [[1.0 / S[0][0]]]
    if m == 2:
        det = S[0][0] * S[1][1] - S[0][1] * S[1][0]
        if det == 0.0:
            return None
        return [[S[1][1] / det, -S[0][1] / det], [-S[1][0] / det, S[0][0] / det]]
    (a, b, c), (d, e, f), (g, h, k) = S
    C = ((e * k - f * h, f * g - d * k, d * h - e * g),
         (c * h - b * k, a * k - c * g, b * g - a * h),
         (b * f - c * e, c * d - a * f, a * e - b * d))
    det = a * C[0][0] + b * C[0][1] + c * C[0][2]
    if det == 0.0:
        return None
    return [[C[j][i] / det for j in range(3)] for i in range(3)]


def _joseph_in_order(P: np.ndarray, K: np.ndarray, H: np.ndarray, R: np.ndarray, PHt: np.ndarray,
                     S) -> np.ndarray:
    """:func:`joseph_update` with every sum over the update's rows in order (:func:`matmul_in_order`),
    as sains/native/update.c transcribes it, for :func:`small_update` and :func:`stacked_update`.
    ``H`` and ``R`` are not needed by this form; they are taken so that the product form can be put in
    its place (``benchmarks/bench_kernels.py``)."""
    kpht = matmul_in_order(K, PHt.T)
    out = P - kpht - kpht.T + matmul_in_order(K, matmul_in_order(np.asarray(S, dtype=float), K.T))
    return 0.5 * (out + out.T)


def _nis_in_order(Sinv: list, inn: list) -> float:
    """``inn^T S^-1 inn`` of a small update (floats, ``Sinv`` m x m), summed in the order update.c's
    ``u_nis`` transcribes."""
    m = len(inn)
    t = [sum_in_order(inn[i] * Sinv[i][j] for i in range(m)) for j in range(m)]
    return sum_in_order(t[j] * inn[j] for j in range(m))


def small_update(P: np.ndarray, H: np.ndarray, R: np.ndarray, innov: np.ndarray, gate: float):
    """The gated Schmidt-Kalman update of at most :data:`SMALL_UPDATE_ROWS` rows, with every sum
    written out in the order that sains/native/update.c transcribes: ``(accepted, nis, P1, K, dx)``
    (``P1``, ``K``, ``dx`` None when not accepted).

    ``P H^T`` sums over the non-zero entries of each row of ``H`` only (a selection, as the
    altimeter's and the ZUPT's rows, is then exact); ``S = H P H^T + R`` is inverted by its
    cofactors; the gain, the correction and the Joseph form
    (``P - K PHt^T - PHt K^T + K S K^T``, :func:`joseph_update`) sum over the m rows in order.
    For one row this is the arithmetic of numpy's products (single products); for three it reorders
    their sums (measured with ``benchmarks/compare_results.py``)."""
    m = len(innov)
    inn = np.asarray(innov, dtype=float).tolist()
    Hl = np.asarray(H, dtype=float).tolist()
    Rl = np.asarray(R, dtype=float).tolist()
    cols = []
    for j in range(m):
        col = None
        for k, hjk in enumerate(Hl[j]):
            if hjk != 0.0:
                col = P[:, k] * hjk if col is None else col + P[:, k] * hjk
        cols.append(np.zeros(P.shape[0]) if col is None else col)
    PHt = np.array(cols).T
    S = []
    for i in range(m):
        row = []
        for j in range(m):
            acc = None
            for k, hik in enumerate(Hl[i]):
                if hik != 0.0:
                    acc = hik * float(PHt[k, j]) if acc is None else acc + hik * float(PHt[k, j])
            row.append((0.0 if acc is None else acc) + Rl[i][j])
        S.append(row)
    Sinv = _small_inverse(S)
    if Sinv is None:
        return False, float("nan"), None, None, None
    nis = _nis_in_order(Sinv, inn)
    if not math.isfinite(nis) or nis > gate:
        return False, nis, None, None, None
    K = np.array([sum_in_order(PHt[:, i] * Sinv[i][j] for i in range(m)) for j in range(m)]).T
    K[CONSIDER] = 0.0  # Schmidt-Kalman: the model states are carried, never estimated
    dx = sum_in_order(K[:, j] * inn[j] for j in range(m))
    return True, nis, _joseph_in_order(P, K, H, R, PHt, S), K, dx


#: the most stars of one frame the compiled stacked update takes (sains/native/update.c's STACK_STARS;
#: sains.blocks.star_sensor.N_SLOTS reports ten)
STACKED_MAX_STARS = 10


def _star_gates(S: np.ndarray, innov: np.ndarray) -> np.ndarray:
    """Each star's normalised innovation against its own 3x3 block of the frame's ``S`` (3n x 3n), with
    the block inverted by its cofactors and the sums of :func:`small_update` (NaN for a singular block)."""
    n = len(innov) // 3
    out = np.empty(n)
    for j in range(n):
        rows = slice(3 * j, 3 * j + 3)
        Sinv = _small_inverse(S[rows, rows].tolist())
        out[j] = math.nan if Sinv is None else _nis_in_order(Sinv, innov[rows].tolist())
    return out


def _cholesky_in_order(S: np.ndarray) -> np.ndarray | None:
    """The lower Cholesky factor of ``S`` with every sum from its first term, left to right (None when a
    pivot is not positive: ``S`` is not positive definite)."""
    m = len(S)
    L = np.zeros((m, m))
    for j in range(m):
        d = float(S[j, j])
        col = S[j + 1:, j]
        if j:
            d = d - sum_in_order((L[j, :j] * L[j, :j]).tolist())
            col = col - np.add.accumulate(L[j + 1:, :j] * L[j, :j], axis=1)[:, -1]
        if not d > 0.0:
            return None
        L[j, j] = math.sqrt(d)
        L[j + 1:, j] = col / L[j, j]
    return L


def _solve_cholesky_in_order(L: np.ndarray, B: np.ndarray) -> np.ndarray:
    """``(L L^T)^-1 B`` for ``B`` (m x k) by forward and back substitution, the sums in order."""
    m = len(L)
    Z = np.empty_like(B)
    for i in range(m):
        acc = B[i] if i == 0 else B[i] - np.add.accumulate(L[i, :i, None] * Z[:i], axis=0)[-1]
        Z[i] = acc / L[i, i]
    W = np.empty_like(B)
    for i in reversed(range(m)):
        acc = Z[i] if i == m - 1 else Z[i] - np.add.accumulate(L[i + 1:, i, None] * W[i + 1:], axis=0)[-1]
        W[i] = acc / L[i, i]
    return W


def star_frame_products(P: np.ndarray, H: np.ndarray, R: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A frame's ``PHt = P H^T`` and ``S = H P H^T + R``, summed over the columns where ``H`` has a
    non-zero entry, in order (:func:`matmul_in_order`): the order of sains/native/update.c."""
    cols = np.flatnonzero(np.any(H != 0.0, axis=0))
    if not len(cols):
        return np.zeros((P.shape[0], len(H))), np.array(R, dtype=float)
    PHt = matmul_in_order(P[:, cols], H[:, cols].T)
    return PHt, matmul_in_order(H[:, cols], PHt[cols]) + R


def stacked_update(P: np.ndarray, H: np.ndarray, R: np.ndarray, PHt: np.ndarray, S: np.ndarray,
                   innov: np.ndarray, gate: float):
    """The gated Schmidt-Kalman update of stacked rows (a star frame's; ``PHt`` and ``S`` of
    :func:`star_frame_products`), with every sum in the order sains/native/update.c transcribes:
    ``(accepted, nis, P1, K, dx)`` as :func:`small_update` (``P1``, ``K``, ``dx`` None when not
    accepted: ``S`` not positive definite, the NIS NaN, or above ``gate``).

    ``S`` is factored by Cholesky, ``K = PHt S^-1`` solved by substitution; the correction and the
    Joseph form (:func:`_joseph_in_order`) are those of :func:`small_update`."""
    L = _cholesky_in_order(S)
    if L is None:
        return False, math.nan, None, None, None
    z = _solve_cholesky_in_order(L, np.asarray(innov, dtype=float)[:, None])[:, 0]
    nis = sum_in_order((z * innov).tolist())
    if not math.isfinite(nis) or nis > gate:
        return False, nis, None, None, None
    K = _solve_cholesky_in_order(L, np.ascontiguousarray(PHt.T)).T.copy()
    K[CONSIDER] = 0.0  # Schmidt-Kalman: the model states are carried, never estimated
    dx = sum_in_order(K[:, j] * innov[j] for j in range(len(innov)))
    return True, nis, _joseph_in_order(P, K, H, R, PHt, S), K, dx


def sum_in_order(terms):
    """``t0 + t1 + ...`` left to right (``sum`` starts from 0, which turns a -0.0 into 0.0)."""
    it = iter(terms)
    acc = next(it)
    for x in it:
        acc = acc + x
    return acc


def _nav_array(nav: NavState) -> np.ndarray:
    """The estimate as the compiled kernels' state array ``(lat, lon, h, v_l, q_lc)`` (the first ten
    entries of the mechanization's)."""
    return np.array([nav.lat_rad, nav.lon_rad, nav.h_m, *nav.v_l_mps.tolist(), *nav.q_lc.tolist()])


def _nav_from_state(st: np.ndarray) -> NavState:
    """The estimate from the first ten entries of a compiled kernel's state array (:func:`_nav_array`)."""
    v = st.tolist()
    return NavState(v[0], v[1], v[2], st[3:6].copy(), st[6:10].copy())


#: the compiled update, propagation and star kernels (sains/native) are written for this error state: its
#: size, the most rows of a small update, the most stars of a frame and the indices of the states they
#: touch; else they are not used
_NATIVE_FITS = (native.UPDATE_SIZE == N_ERR and native.UPDATE_MAX_ROWS == SMALL_UPDATE_ROWS
                and native.UPDATE_MAX_STARS == STACKED_MAX_STARS
                and bool(native.PROPAGATE_LAYOUT)
                and all(IDX[k].start == i for k, i in native.PROPAGATE_LAYOUT.items())
                and bool(native.STAR_LAYOUT) and all(IDX[k].start == i for k, i in native.STAR_LAYOUT.items()))

#: the consider states as a byte mask, for the compiled update
_CONSIDER_MASK = np.zeros(N_ERR, dtype=np.uint8)
_CONSIDER_MASK[CONSIDER] = 1
#: the error-state rows of east, north and up (longitude, latitude, height)
_ENU_ROWS = [1, 0, 2]
#: the rows of the altimeter's and the zero-velocity update's H: constant, read-only
_H_ALT = np.zeros((1, N_ERR))
_H_ALT[0, 2] = 1.0
_H_ZUPT = np.zeros((3, N_ERR))
_H_ZUPT[:, 3:6] = np.eye(3)
_H_ALT.setflags(write=False)
_H_ZUPT.setflags(write=False)
_CONSIDER_AT = _CONSIDER_MASK.ctypes.data  # its address, for the kernels (the array lives as long as the module)


def star_prediction(nav: NavState, sens: np.ndarray, s_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Predicted star measurement (eq. 9, without noise) and its Jacobian (3 x N_ERR)."""
    y, H = star_predictions_fast(nav, sens, np.asarray(s_m, dtype=float).reshape(1, 3))
    return y[0], H


def star_predictions(nav: NavState, sens: np.ndarray, s_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`star_prediction` of the ``n`` almanac directions ``s_m`` (n x 3) of one frame at once:
    the predictions (n x 3) and the stacked Jacobian (3n x N_ERR, star ``j`` in rows ``3j..3j+2``).

    ``y = M_s (mat_lc^T mat_lm s_m' + b_s)`` with ``M_s = I + Y(ns) + diag(xs)`` and
    ``s_m' = s_m + rot x s_m``; the frame's matrices are formed once.  Every product of three-vectors
    and 3x3 matrices sums in one order (:func:`_mm3`), the order sains/native/predict.c transcribes
    (compiled, :func:`star_predictions_fast` calls it: the same bits).
    """
    c_lc = quat_to_mat(nav.q_lc)
    c_lm = mat_lm(nav.lat_rad, nav.lon_rad)
    rot = sens[_S["rot"]]
    s_m0 = np.asarray(s_m, dtype=float)
    s_m = s_m0
    if rot.any():  # the estimated rotation of the true planet-fixed frame (zero: exactly s_m)
        s_m = s_m0 + np.cross(rot, s_m0)
    s_l = _rows3(s_m, c_lm.T)
    b_s = sens[_S["bs"]]
    m_s = np.eye(3) + nonorthogonality_matrix(sens[_S["ns"]]) + np.diag(sens[_S["xs"]])
    u = _rows3(s_l, c_lc) + b_s  # s_c + b_s
    y = _rows3(u, m_s.T)
    d_lat, d_lon = mat_lm_partials(nav.lat_rad, nav.lon_rad)
    mct = _mm3(m_s, c_lc.T)
    n = len(s_m)
    H = np.zeros((n, 3, N_ERR))
    H[:, :, 0] = _rows3(s_m, _mm3(mct, d_lat).T)
    H[:, :, 1] = _rows3(s_m, _mm3(mct, d_lon).T)
    # mct @ skew(s_l): column k is mct @ (s_l x e_k), i.e. -(mct @ skew(e_k)) @ s_l
    H[:, :, 6:9] = _mm3(mct, _skews(s_l))
    H[:, :, IDX["bs"]] = m_s
    k = np.arange(3)
    H[:, k, IDX["xs"].start + k] = u
    ns = IDX["ns"].start  # nonorthogonality_jacobian(u), row by row
    H[:, 0, ns] = -u[:, 2]
    H[:, 0, ns + 1] = u[:, 1]
    H[:, 1, ns + 2] = u[:, 2]
    H[:, 1, ns + 3] = -u[:, 0]
    H[:, 2, ns + 4] = -u[:, 1]
    H[:, 2, ns + 5] = u[:, 0]
    H[:, :, IDX["rot"]] = _mm3(_mm3(-mct, c_lm), _skews(s_m0))
    return y, H.reshape(3 * n, N_ERR)


def star_predictions_fast(nav: NavState, sens: np.ndarray, s_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`star_predictions`, compiled when the kernels are and fit this error state (the same bits)."""
    kernel = native.STAR_PREDICTIONS
    sens = np.ascontiguousarray(sens, dtype=float)
    if kernel is None or not _NATIVE_FITS or sens.shape != (N_SENS,):
        return star_predictions(nav, sens, s_m)
    s_m = np.ascontiguousarray(s_m, dtype=float).reshape(-1, 3)
    n = len(s_m)
    st = _nav_array(nav)
    y = np.empty((n, 3))
    H = np.empty((3 * n, N_ERR))
    kernel(st.ctypes.data, sens.ctypes.data, s_m.ctypes.data, n, y.ctypes.data, H.ctypes.data)
    return y, H


def star_frame_setup(nav: NavState, sens: np.ndarray, s_m: np.ndarray, s_meas: np.ndarray, r_star: float,
                     r_almanac: float, exposure_s: float, omega_c: np.ndarray):
    """A star frame's innovations ``r`` (3n), stacked ``H`` (3n x N_ERR) and block-diagonal ``R`` (3n x 3n) from
    the almanac's directions ``s_m`` and the measured ``s_meas`` (n x 3 each): :func:`star_predictions`, then per
    star white noise ``r_star`` (with the smear of a camera turning at ``omega_c`` over ``exposure_s``) on every
    axis and the almanac's error ``r_almanac`` across the line of sight, ``white I + r_almanac (I - u u^T)``.
    The norms sum in the order of :func:`sains.geodesy.dot3_rows` (``sains/native/predict.c``)."""
    y, H = star_predictions(nav, sens, s_m)
    n = len(y)
    r = (s_meas - y).reshape(3 * n)
    u = y / np.sqrt(dot3_rows(y, y))[:, None]
    smear = np.zeros(n)
    if exposure_s > 0.0:  # sains.indexing.star_smear_variances, its sum in dot3_rows's order
        streak = exposure_s * cross_rows(omega_c, u)
        smear = dot3_rows(streak, streak) / 12.0
    white = r_star + smear
    blocks_r = white[:, None, None] * np.eye(3) + r_almanac * (np.eye(3) - u[:, :, None] * u[:, None, :])
    R = np.zeros((n, 3, n, 3))
    stars = np.arange(n)
    R[stars, :, stars, :] = blocks_r
    return r, H, R.reshape(3 * n, 3 * n)


def _mm3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``a @ b`` of 3x3 matrices (broadcast over leading axes) with each sum in one order,
    ``(a_i0 b_0j + a_i1 b_1j) + a_i2 b_2j`` (``@`` leaves its order to BLAS)."""
    return (a[..., :, 0:1] * b[..., 0:1, :] + a[..., :, 1:2] * b[..., 1:2, :]) + a[..., :, 2:3] * b[..., 2:3, :]


def _rows3(v: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``v @ b`` of rows ``v`` (n x 3) and a 3x3 matrix in the order of :func:`_mm3`."""
    return (v[:, 0:1] * b[0] + v[:, 1:2] * b[1]) + v[:, 2:3] * b[2]


def _skews(v: np.ndarray) -> np.ndarray:
    """:func:`skew` of each row of ``v`` (n x 3): n x 3 x 3."""
    out = np.zeros((len(v), 3, 3))
    out[:, 0, 1], out[:, 0, 2] = -v[:, 2], v[:, 1]
    out[:, 1, 0], out[:, 1, 2] = v[:, 2], -v[:, 0]
    out[:, 2, 0], out[:, 2, 1] = -v[:, 1], v[:, 0]
    return out


#: where the compiled mechanization finds the instrument estimates it corrects the increments with
#: (sains/native/mechanization.c): ba, xa, na, bg, xg, ng in the estimates' array
_NATIVE_SENS_OFFSETS = (ctypes.c_int * 6)(*(_S[k].start for k in ("ba", "xa", "na", "bg", "xg", "ng")))

#: a case turning faster than this relative to inertial space is "turning" for the covariance
#: propagation (14 times Mars's spin, 1.0e-3 rad/s = 0.057 deg/s; far above any gyro bias)
TURN_RATE_RADPS = 1.0e-3
_TURN_SUMS = {"c": (3, 3), "f_l": 3, "ca": (3, 3), "cna": (3, 6), "cw": (3, 3), "cnw": (3, 6)}


class _KernelArgs:
    """The compiled kernels' array arguments, made once per filter with their addresses (an array's
    ``.ctypes.data`` costs a microsecond and a half each time): the covariance, the estimate, the
    instrument estimates and the largest measurement a kernel takes (a star frame's).  A kernel
    works on copies of the filter's arrays in these, and the filter takes copies of them back."""

    def __init__(self):
        m, n = 3 * STACKED_MAX_STARS, N_ERR
        self.P, self.st, self.sens = np.empty((n, n)), np.empty(native.STATE_SIZE), np.empty(N_SENS)
        self.H, self.R, self.innov = np.empty(m * n), np.empty(m * m), np.empty(m)
        self.dx, self.nis, self.ok = np.empty(n), np.empty(STACKED_MAX_STARS), np.empty(STACKED_MAX_STARS, np.uint8)
        self.work = np.empty(native.UPDATE_STARS_WORK)
        self.mech_prm = np.empty(native.PARAM_SIZE)
        self.s_m, self.s_meas, self.frame_prm = np.empty(m), np.empty(m), np.empty(native.STAR_FRAME_PARAM_SIZE)
        self.prop_prm = np.empty(native.PROPAGATE_SIZE - 100 * N_ERR)
        self.g, self.f, self.w, self.qc = np.empty(21), np.empty(3), np.empty(3), np.empty(N_ERR)
        self.nis1, self.why = ctypes.c_double(), ctypes.c_int(0)
        self.nis1_ref, self.why_ref = ctypes.byref(self.nis1), ctypes.byref(self.why)
        for name in ("P", "st", "sens", "H", "R", "innov", "dx", "nis", "ok", "work", "mech_prm", "prop_prm", "g",
                     "f", "w", "qc", "s_m", "s_meas", "frame_prm"):
            setattr(self, name + "_at", getattr(self, name).ctypes.data)

    def load(self, nav: NavState, sens: np.ndarray, P: np.ndarray | None = None) -> None:
        """The estimate (:func:`_nav_array`'s entries), the instrument estimates and, given, the covariance."""
        st = self.st
        st[0], st[1], st[2] = nav.lat_rad, nav.lon_rad, nav.h_m
        st[3:6] = nav.v_l_mps
        st[6:10] = nav.q_lc
        self.sens[:] = sens
        if P is not None:
            np.copyto(self.P, P)

    def measurement(self, innov, H, R) -> int:
        """An update's innovation (m), rows of H (m x N_ERR) and R (m x m), as C arrays; returns m."""
        m = len(innov)
        self.innov[:m] = innov
        self.H[:m * N_ERR] = np.ravel(H)
        self.R[:m * m] = np.ravel(R)
        return m


class SainsEkf:
    """The filter: propagation from IMU increments and the measurement updates."""

    def __init__(self, body: Body, gravity, config: FilterConfig, star_directions_pf=None):
        """``star_directions_pf(t_tdb_s, site_r_m, hips) -> (n, 3)`` gives almanac ``s_m``."""
        self.body = body
        self.gravity = gravity
        self.cfg = config
        self.mech = Mechanization(body, gravity, motion_corrections=config.motion_corrections)
        self.star_directions_pf = star_directions_pf
        self.nav = NavState(0.0, 0.0, 0.0)
        self.sens = np.zeros(N_SENS)
        self.P = np.zeros((N_ERR, N_ERR))
        self.t_nav_s = 0.0
        self._acc_dt = 0.0
        self._acc_dv = np.zeros(3)
        self._acc_dth = np.zeros(3)
        self._last_f_meas = np.zeros(3)
        self._last_omega_meas = np.zeros(3)
        #: interval sums of the attitude-dependent terms of F while the case turns (None: at rest)
        self._turn: dict | None = None
        self._omega_c = np.zeros(3)  # the last corrected inertial rate, case frame (star smear)
        self.counts = {k: 0 for k in COUNTERS}
        self.last_nis = {"star": float("nan"), "alt": float("nan"), "zupt": float("nan"), "speed": float("nan")}
        self.last_star_innov = np.zeros(0)
        self._defl_cache: tuple | None = None
        self.gate = {m: chi2_quantile(config.gate_probability, m) for m in (1, 3)}
        # star noise, with the time-tag jitter (the sky turns by omega * dt) in quadrature
        self._r_star = (max(config.star_noise_sigma_rad, MIN_STAR_SIGMA_RAD) ** 2
                        + (body.omega_radps * config.time_tag_jitter_sigma_s) ** 2)
        # catalogue errors are constant per star: treated as part of the almanac error (white)
        self._r_almanac = config.star_almanac_error_sigma_rad ** 2 + config.catalogue_sigma_rad ** 2
        self.p_version = 0  # incremented whenever P changes
        self._kargs: _KernelArgs | None = None  # the compiled kernels' arguments (made on first use)
        self._corr: tuple | None = None  # cached (I - Y - Xi) of the accelerometers and gyros
        self._qc_diag = self._process_noise_diag()
        #: optional operation log for linear covariance analysis (orchestrator/budget.py): when a
        #: list, propagate_covariance appends ("propagate", phi, qc_diag, dt_s, t_nav_s, (lat, lon, h))
        #: and every accepted update appends ("update", kind, H, R, K) with kind star/alt/zupt/speed,
        #: then ("reset", rows) with the attitude rows of the reset Jacobian (see :func:`reset_rows`);
        #: None (the default) records nothing
        self.recorder: list | None = None

    # -- set-up --------------------------------------------------------------------
    def initial_transform(self, lat_rad: float) -> np.ndarray:
        """``T`` with ``dx = T dz``: the initial errors from independent ones.

        The initial attitude is a star-camera fix: known to ``init_sigma_tilt_rad``
        / ``init_sigma_heading_rad`` relative to the planet-fixed frame, while the
        position is uncertain by ``init_sigma_north_m``/``init_sigma_east_m``.  In the
        filter's error state (attitude relative to the locally level frame of
        the estimated position) this gives ``dtheta = dtheta_m - eps(dr)``,
        where ``eps = (-dlat, dlon cos(lat), dlon sin(lat))`` is the rotation
        of the locally level frame by the position error (the integral of
        eq. 18's transport rate).  Without this correlation an attitude prior
        would act as a tilt prior and so as position information the filter
        does not have.
        """
        T = np.eye(N_ERR)
        T[6, 0] = 1.0
        T[7, 1] = -math.cos(lat_rad)
        T[8, 1] = -math.sin(lat_rad)
        return T

    def initial_covariance(self, lat_rad: float, h_m: float) -> np.ndarray:
        """``P0`` of eq. (25): ``T diag(sigma^2) T^T`` (diagonal but for the attitude-position terms)."""
        D = self.initial_sigmas(lat_rad, h_m) ** 2
        T = self.initial_transform(lat_rad)
        return (T * D) @ T.T

    def initial_sigmas(self, lat_rad: float, h_m: float) -> np.ndarray:
        """1-sigma of the independent initial errors ``dz`` (see :meth:`initial_transform`)."""
        c = self.cfg
        rm, rp = radii_of_curvature(self.body, lat_rad)
        sig = np.zeros(N_ERR)
        sig[0] = c.init_sigma_north_m / (rm + h_m)
        sig[1] = c.init_sigma_east_m / ((rp + h_m) * math.cos(lat_rad))
        sig[2] = c.init_sigma_up_m
        sig[3:6] = c.init_sigma_v_mps
        sig[6:8] = c.init_sigma_tilt_rad
        sig[8] = c.init_sigma_heading_rad
        sig[9:] = self.instrument_sigmas()
        return sig

    def instrument_sigmas(self) -> np.ndarray:
        """Prior 1-sigma of the 44 model parameters, in error-state order (indices 9..52)."""
        c = self.cfg
        per_group = {"ba": c.accel_bias_sigma_mps2, "bg": c.gyro_bias_sigma_radps, "bs": c.star_bias_sigma,
                     "xa": c.accel_scale_sigma, "xg": c.gyro_scale_sigma, "xs": c.star_scale_sigma,
                     "na": c.accel_nonorth_sigma_rad, "ng": c.gyro_nonorth_sigma_rad, "ns": c.star_nonorth_sigma_rad,
                     "dfl": c.deflection_sigma_rad, "dgu": c.gravity_disturbance_sigma_mps2,
                     "rot": c.pf_rotation_sigma_rad, "odo": c.odometer_scale_sigma,
                     "tt": c.turntable_home_error_sigma_rad}
        sig = np.zeros(N_SENS)
        for key, value in per_group.items():
            sig[_S[key]] = value
        # a time-tag bias dt turns the sky about the spin axis by omega dt, as a frame rotation would
        rz = _S["rot"].start + 2
        sig[rz] = math.hypot(sig[rz], self.body.omega_radps * c.time_tag_bias_sigma_s)
        return sig

    def reset(self, nav: NavState, P0: np.ndarray, sens0: np.ndarray | None = None, t_nav_s: float = 0.0):
        self.nav = nav.copy()
        self.sens = np.zeros(N_SENS) if sens0 is None else np.asarray(sens0, dtype=float).copy()
        self.P = np.array(P0, dtype=float)
        self.p_version += 1
        self._corr = None
        self._sync_models()
        self.t_nav_s = t_nav_s
        self._acc_dt = 0.0
        self._acc_dv[:] = 0.0
        self._acc_dth[:] = 0.0
        self._turn = None
        self.mech.prev = None

    def _process_noise_diag(self) -> np.ndarray:
        c = self.cfg
        q = np.zeros(N_ERR)
        q[3:6] = c.accel_noise_mps2_per_rthz**2
        q[6:9] = c.gyro_noise_radps_per_rthz**2
        # the instrument errors' random walks keep their gains from vanishing (eq. 23)
        q[9:] = c.instrument_q_fraction_per_s * self.instrument_sigmas() ** 2
        return q

    def _sync_models(self) -> None:
        """Give the mechanization the model states of a reset or restored state (what the field
        omits; the updates never change them: they are consider states)."""
        d = self.sens[_S["dfl"]]
        self.mech.deflection_rad = (float(d[0]), float(d[1]))
        self.mech.dg_up_mps2 = float(self.sens[_S["dgu"]][0])

    # -- propagation ---------------------------------------------------------------
    def _corrections(self) -> tuple[np.ndarray, np.ndarray]:
        """``(I - Y - Xi)`` of the accelerometers and of the gyros, kept until the estimates change."""
        if self._corr is None:
            s = self.sens
            ma = np.eye(3) - nonorthogonality_matrix(s[_S["na"]]) - np.diag(s[_S["xa"]])
            mg = np.eye(3) - nonorthogonality_matrix(s[_S["ng"]]) - np.diag(s[_S["xg"]])
            self._corr = (ma, mg)
        return self._corr

    def correct_increments(self, dv_meas_c_mps: np.ndarray, dtheta_meas_c_rad: np.ndarray, dt_s):
        """Eqs. (3) and (6) applied to the increments of n intervals (rows of n x 3, ``dt_s`` n):
        ``(I - Y - Xi) d - b dt``, as sums of columns (:func:`sains.geodesy.mat3_rows`: the same bits
        for one row or many)."""
        s = self.sens
        ma, mg = self._corrections()
        dt = np.reshape(dt_s, (-1, 1))
        return (mat3_rows(ma, dv_meas_c_mps) - s[_S["ba"]] * dt,
                mat3_rows(mg, dtheta_meas_c_rad) - s[_S["bg"]] * dt)

    def propagate(self, dv_meas_c_mps: np.ndarray, dtheta_meas_c_rad: np.ndarray, dt_s: float) -> None:
        """Mechanize one IMU interval; propagate P when ``cov_dt_s`` has accumulated.

        While the case turns (a rate above :data:`TURN_RATE_RADPS`), the attitude-dependent
        terms of F are averaged over the covariance interval (each IMU interval with its
        mid-interval attitude) rather than taken at the interval's end; a change between
        turning and rest first closes the interval accumulated so far.
        """
        self.propagate_intervals(np.reshape(dv_meas_c_mps, (1, 3)), np.reshape(dtheta_meas_c_rad, (1, 3)),
                                 np.array([dt_s], dtype=float))

    def propagate_intervals(self, dv_meas_c_mps: np.ndarray, dtheta_meas_c_rad: np.ndarray,
                            dt_s: np.ndarray) -> None:
        """:meth:`propagate` of n IMU intervals one after the other (rows of the n x 3 increments,
        ``dt_s`` n), their corrections (eqs. 3 and 6) made at once: the instrument estimates do not
        change between intervals (only the updates change them)."""
        if native.MECHANIZATION is None or self.mech.motion_corrections:
            dv_c, dth_c = self.correct_increments(dv_meas_c_mps, dtheta_meas_c_rad, dt_s)
            for j, dt in enumerate(dt_s.tolist()):
                self._propagate_corrected(dv_meas_c_mps[j], dtheta_meas_c_rad[j], dv_c[j], dth_c[j], dt)
            return
        # the compiled kernel (corrections and mechanization at rest), the Python code for what it hands back
        rows = tuple(np.ascontiguousarray(a, dtype=np.float64) for a in (dv_meas_c_mps, dtheta_meas_c_rad, dt_s))
        addr = [a.ctypes.data for a in rows]  # rows of 3 doubles one after the other; n doubles
        j, n = 0, len(rows[2])
        while j < n:
            if self._turn is None:
                done, why = self._mechanize_native(addr, j, n)
                j += done
                if why == native.COVARIANCE_DUE:
                    self.propagate_covariance()
                    continue
                if j == n:
                    break
            # a turning case, a gravity refresh: interval j in Python (its corrections are those of all rows)
            dv_c, dth_c = self.correct_increments(rows[0][j:j + 1], rows[1][j:j + 1], rows[2][j:j + 1])
            self._propagate_corrected(rows[0][j], rows[1][j], dv_c[0], dth_c[0], float(rows[2][j]))
            j += 1

    def _mechanize_native(self, addr: list[int], j: int, n: int) -> tuple[int, int]:
        """:meth:`_propagate_corrected` of intervals ``j, j+1, ... n-1`` of a case at rest, with their
        corrections, in C (:mod:`sains.native`), the same bits; ``addr``: the addresses of the measured
        increments (n x 3 each) and of the intervals (n), C-contiguous doubles.  Returns how many
        intervals it did and why it stopped."""
        g = self.mech._g.native_terms()
        if g is None:
            return 0, native.GRAVITY_MOVE  # no gravity key yet: the Python path makes it
        a = self._kernel_args()
        a.load(self.nav, self.sens)
        st = a.st
        st[10:21] = (self.t_nav_s, self._acc_dt, *self._acc_dv.tolist(), *self._acc_dth.tolist(),
                     *self._omega_c.tolist())
        body, mech = self.body, self.mech
        prm = a.mech_prm
        prm[:] = (body.a_m, body.e2, body.omega_radps, *g, *mech.deflection_rad, mech.dg_up_mps2,
                  TURN_RATE_RADPS, self.cfg.cov_dt_s - 1e-9)
        done = native.MECHANIZATION(a.st_at, a.mech_prm_at, a.sens_at, _NATIVE_SENS_OFFSETS,
                                    addr[0] + 24 * j, addr[1] + 24 * j, addr[2] + 8 * j, n - j, a.why_ref)
        why = a.why
        if done:
            self.nav = _nav_from_state(st)
            self.t_nav_s, self._acc_dt = float(st[10]), float(st[11])
            self._acc_dv = st[12:15].copy()
            self._acc_dth = st[15:18].copy()
            self._omega_c = st[18:21].copy()
        return done, why.value

    def _propagate_corrected(self, dv_meas_c_mps: np.ndarray, dtheta_meas_c_rad: np.ndarray, dv_c: np.ndarray,
                             dth_c: np.ndarray, dt_s: float) -> None:
        """:meth:`propagate` after the corrections: the measured and the corrected increments."""
        tx, ty, tz = dth_c.tolist()
        turning = tx * tx + ty * ty + tz * tz > (TURN_RATE_RADPS * dt_s) ** 2  # the compiled kernel's test
        if turning != (self._turn is not None) and self._acc_dt > 0.0:
            self.propagate_covariance()
        if turning and self._turn is None:
            self._turn = {k: np.zeros(n) for k, n in _TURN_SUMS.items()}
        q0 = self.nav.q_lc
        self.nav = self.mech.step(self.nav, dv_c, dth_c, dt_s)
        if dt_s > 0.0:
            self._omega_c = dth_c / dt_s
        if turning:
            qm = q0 + self.nav.q_lc if float(q0 @ self.nav.q_lc) >= 0.0 else q0 - self.nav.q_lc
            c = quat_to_mat(qm / np.linalg.norm(qm))  # mid-interval attitude (single-axis slerp)
            t = self._turn
            t["c"] += c * dt_s
            t["f_l"] += c @ dv_c
            t["ca"] += c * dv_meas_c_mps
            t["cna"] += c @ nonorthogonality_jacobian(dv_meas_c_mps)
            t["cw"] += c * dtheta_meas_c_rad
            t["cnw"] += c @ nonorthogonality_jacobian(dtheta_meas_c_rad)
        self.t_nav_s += dt_s
        self._acc_dt += dt_s
        self._acc_dv += dv_meas_c_mps
        self._acc_dth += dtheta_meas_c_rad
        if self._acc_dt >= self.cfg.cov_dt_s - 1e-9:
            self.propagate_covariance()

    def propagate_covariance(self) -> None:
        dt = self._acc_dt
        if dt <= 0.0:
            return
        f_meas = self._acc_dv / dt
        omega_meas = self._acc_dth / dt
        self._last_f_meas, self._last_omega_meas = f_meas, omega_meas
        if native.PROPAGATE is not None and _NATIVE_FITS and self._turn is None and self.recorder is None:
            self.P = self._propagated_native(f_meas, omega_meas, dt)
        else:
            F = error_jacobian(self.body, self.gravity, self.nav, self.sens, f_meas, omega_meas)
            if self._turn is not None:  # interval means of the attitude-dependent terms
                t = {k: v / dt for k, v in self._turn.items()}
                F[3:6, 6:9] = -skew(t["f_l"])
                F[3:6, IDX["ba"]] = -t["c"]
                F[3:6, IDX["xa"]] = -t["ca"]
                F[3:6, IDX["na"]] = -t["cna"]
                F[6:9, IDX["bg"]] = -t["c"]
                F[6:9, IDX["xg"]] = -t["cw"]
                F[6:9, IDX["ng"]] = -t["cnw"]
                self._turn = None
            phi_top = transition_rows(F, dt)
            self.P = propagate_blocked(self.P, phi_top, self._qc_diag, dt)
            if self.recorder is not None:
                phi = np.eye(N_ERR)
                phi[:N_DYN] = phi_top
                self.recorder.append(("propagate", phi, self._qc_diag, dt, self.t_nav_s,
                                      (self.nav.lat_rad, self.nav.lon_rad, self.nav.h_m)))
        self.p_version += 1
        self._acc_dt = 0.0
        self._acc_dv[:] = 0.0
        self._acc_dth[:] = 0.0

    def _propagated_native(self, f_meas: np.ndarray, omega_meas: np.ndarray, dt: float) -> np.ndarray:
        """The covariance :meth:`propagate_covariance` makes without a turn, by sains/native/propagate.c
        (the same bits): the gravity samples in Python, the rest in C."""
        a = self._kernel_args()
        a.g[:] = gravity_samples(self.body, self.gravity, self.nav)
        nav, b = self.nav, self.body
        a.prop_prm[:] = (b.a_m, b.e2, b.omega_radps, float(nav.lat_rad), float(nav.h_m), *nav.v_l_mps.tolist(),
                         *nav.q_lc.tolist(), dt, *GRADIENT_STEPS)
        a.sens[:] = self.sens
        a.f[:] = f_meas
        a.w[:] = omega_meas
        a.qc[:] = self._qc_diag
        P = np.array(self.P, dtype=float, order="C")
        native.PROPAGATE(P.ctypes.data, a.prop_prm_at, a.sens_at, a.f_at, a.w_at, a.g_at, a.qc_at, None)
        return P

    # -- updates ---------------------------------------------------------------------
    def _apply(self, innov: np.ndarray, H: np.ndarray, R: np.ndarray, gate: float, kind: str = ""):
        """Gate, then Joseph-form update and injection.  Returns (accepted, nis).

        An update of at most :data:`SMALL_UPDATE_ROWS` rows (the altimeter, the ZUPT, the odometer, a
        star alone) is :func:`small_update`, compiled when the kernels are (the same bits); more rows
        (a star frame's come through :meth:`_star_frame`) are :func:`stacked_update`."""
        if len(innov) <= SMALL_UPDATE_ROWS:
            return self._apply_small(innov, H, R, gate, kind)
        PHt, S = star_frame_products(self.P, H, R)
        ok, nis, P, K, dx = stacked_update(self.P, H, R, PHt, S, innov, gate)
        if ok:
            self._take_update(P, K, dx, H, R, kind)
        return ok, nis

    def _take_update(self, P: np.ndarray, K: np.ndarray, dx: np.ndarray, H: np.ndarray, R: np.ndarray,
                     kind: str) -> None:
        """An update made in Python: its covariance, its record (with a recorder) and its correction."""
        self.P = P
        if self.recorder is not None:
            self.recorder.append(("update", kind, H, R, K))
        self._inject_and_reset(dx)

    def _inject_and_reset(self, dx: np.ndarray) -> None:
        """Move the estimate by ``dx`` (zero on the consider states) and re-express the covariance
        about it: ``P <- J P J^T``, ``J`` the identity but for rows 6-8 (:func:`reset_rows`); compiled
        when the kernels are (the same bits) and there is no recorder."""
        if native.INJECT_RESET is not None and _NATIVE_FITS and self.recorder is None:
            a = self._kernel_args()
            a.load(self.nav, self.sens, self.P)
            a.dx[:] = dx
            native.INJECT_RESET(a.P_at, a.st_at, a.sens_at, a.dx_at)
            self._take_estimate(_nav_from_state(a.st), a.sens.copy(), a.P.copy())
            return
        nav0 = self.nav
        nav1, sens1 = _inject(nav0, self.sens, dx)
        rows = _reset_rows(nav0.lat_rad, nav0.lon_rad, nav1.lat_rad, nav1.lon_rad, dx.tolist())
        if self.recorder is not None:
            a = np.zeros((3, 9))
            a[:, RESET_COLUMNS] = rows
            self.recorder.append(("reset", a))
        self._take_estimate(nav1, sens1, _apply_reset(self.P, rows))

    def _take_estimate(self, nav: NavState, sens: np.ndarray, P: np.ndarray) -> None:
        """An update's estimate and covariance; the corrections of the increments follow the estimates."""
        self.nav, self.sens, self.P = nav, sens, P
        self.p_version += 1
        self._corr = None

    def _kernel_args(self) -> _KernelArgs:
        if self._kargs is None:
            self._kargs = _KernelArgs()
        return self._kargs

    def _apply_small(self, innov, H, R, gate: float, kind: str):
        """:meth:`_apply` of an update of at most :data:`SMALL_UPDATE_ROWS` rows: the compiled kernel
        when there is one (and no recorder), else :func:`small_update` and the injection in Python."""
        kernel = native.UPDATE_SMALL
        if kernel is not None and _NATIVE_FITS and self.recorder is None:
            a = self._kernel_args()
            m = a.measurement(innov, H, R)
            a.load(self.nav, self.sens, self.P)
            status = kernel(a.P_at, a.H_at, a.R_at, a.innov_at, m, gate, _CONSIDER_AT, a.st_at, a.sens_at,
                            a.nis1_ref)
            if status != native.ACCEPTED:
                return False, a.nis1.value
            self._take_estimate(_nav_from_state(a.st), a.sens.copy(), a.P.copy())
            return True, a.nis1.value
        ok, nis, P, K, dx = small_update(self.P, H, R, innov, gate)
        if ok:
            self._take_update(P, K, dx, H, R, kind)
        return ok, nis

    def update_stars(self, t_tdb_s: float, hips, s_meas: np.ndarray) -> tuple[int, int]:
        """The star updates of one frame (eq. 9), batched: one stacked ``H``.  Returns (accepted, rejected).

        Every star is predicted and linearised at the frame's prior estimate and gated on its own
        normalised innovation (3 dof, against its block of ``S = H P H^T + R``); the accepted stars
        then update the filter at once with the stacked ``H`` and the block-diagonal ``R``.  For
        uncorrelated star noise this is the sequential update of the same stars but for the point of
        linearisation (sequential updates relinearise after each star) and the gate, which sees the
        prior rather than the partly updated covariance.  A star the gate rejects at the prior is
        tried again, alone, at the updated estimate (the sequential update's behaviour when the prior
        is far off).  The differences from the sequential update are measured in the README
        ("Measured speed", batched star updates).
        """
        self.propagate_covariance()
        hips = hips.tolist() if isinstance(hips, np.ndarray) and hips.dtype.kind in "iu" else [int(h) for h in hips]
        s_meas = np.asarray(s_meas, dtype=float).reshape(-1, 3)
        if hips and math.isfinite(float(s_meas.sum())) and min(hips) > 0:  # every star valid (the usual)
            good = list(range(len(hips)))
        else:
            good = np.flatnonzero(np.isfinite(s_meas).all(axis=1) & (np.array(hips, dtype=np.int64) > 0)).tolist()
        n_bad = len(hips) - len(good)
        self.counts["star_invalid"] += n_bad
        self.counts["star_rejected"] += n_bad
        if not good:
            return 0, n_bad
        site = geodetic_to_pf(self.body, self.nav.lat_rad, self.nav.lon_rad, self.nav.h_m)
        every = n_bad == 0
        s_m_all = np.atleast_2d(self.star_directions_pf(t_tdb_s, site, hips if every else [hips[k] for k in good]))
        n = len(good)
        # the frame's S, formed once: each star's gate is its own 3x3 block, and the stacked update
        # of the stars that pass takes its rows and columns (the same sums as forming them anew)
        r, _, R, ok, nis = self._star_frame(s_m_all, s_meas if every else s_meas[good])
        # a star gated out at the prior gets a second look at the updated estimate, one at a time (what
        # the sequential update does): a large prior error (the first frames) makes the prior's
        # linearisation of a good star too far off, where an outlier stays out
        for j in ([] if ok.all() else np.flatnonzero(~ok)):
            y, Hj = star_prediction(self.nav, self.sens, s_m_all[j])
            rows = slice(3 * j, 3 * j + 3)
            r[rows] = s_meas[good[j]] - y
            ok[j], nis[j] = self._apply(r[rows], Hj, R[rows, rows], self.gate[3], "star")
        acc = int(ok.sum())
        rej = n - acc
        self.counts["star_accepted"] += acc
        self.counts["star_rejected"] += rej
        # the mean's sum and division (np.mean: add.reduce, then / count), without its wrappers
        self.last_nis["star"] = float(np.add.reduce(nis if acc == n else nis[ok])) / acc if acc else float("nan")
        self.last_star_innov = r
        return acc, rej + n_bad

    def _star_frame(self, s_m: np.ndarray, s_meas: np.ndarray):
        """Gate each star of a frame (almanac directions ``s_m``, measured ``s_meas``, n x 3 each) at the prior
        and update with those that pass: ``(r, H, R, ok, nis)``, the frame's innovations, stacked ``H`` and
        ``R`` (:func:`star_frame_setup`) and per star whether it passed and its NIS.

        Two or more stars: :func:`stacked_update` of their rows and columns of the frame's products
        (:func:`star_frame_products`), compiled when the kernels are (sains/native/predict.c and update.c, the
        same bits); one star: :meth:`_apply` (a small update).  A stacked update that cannot be made (``S``
        not positive definite) applies nothing and leaves every star to its second look."""
        n = len(s_m)
        kernel, setup = native.UPDATE_STARS, native.STAR_FRAME_SETUP
        if (kernel is not None and setup is not None and _NATIVE_FITS and self.recorder is None
                and n <= STACKED_MAX_STARS and self.sens.shape == (N_SENS,)):
            a = self._kernel_args()
            a.load(self.nav, self.sens, self.P)
            m = 3 * n
            a.s_m[:m] = np.ravel(s_m)
            a.s_meas[:m] = np.ravel(s_meas)
            a.frame_prm[:] = (self._r_star, self._r_almanac, self.cfg.star_exposure_s, *self._omega_c.tolist())
            setup(a.st_at, a.sens_at, a.s_m_at, a.s_meas_at, n, a.frame_prm_at, a.innov_at, a.H_at, a.R_at)
            r, H, R = a.innov[:m].copy(), a.H[:m * N_ERR].reshape(m, N_ERR).copy(), a.R[:m * m].reshape(m, m).copy()
            a.ok[:n] = 0
            status = kernel(a.P_at, a.H_at, a.R_at, a.innov_at, n, self.gate[3], _CONSIDER_AT, a.st_at, a.sens_at,
                            a.ok_at, a.nis_at, a.work_at)
            ok = a.ok[:n].astype(bool)
            nis = a.nis[:n].copy()
            if status > 0:
                self._take_estimate(_nav_from_state(a.st), a.sens.copy(), a.P.copy())
                return r, H, R, ok, nis
            if status < 0:
                ok[:] = False
                return r, H, R, ok, nis
        else:
            r, H, R = star_frame_setup(self.nav, self.sens, s_m, s_meas, self._r_star, self._r_almanac,
                                       self.cfg.star_exposure_s, self._omega_c)
            PHt, S = star_frame_products(self.P, H, R)
            nis = _star_gates(S, r)
            ok = np.isfinite(nis) & (nis <= self.gate[3])
            if ok.sum() >= 2:
                sel = np.repeat(ok, 3)
                Hs, Rs = H[sel], R[np.ix_(sel, sel)]
                applied, _, P1, K, dx = stacked_update(self.P, Hs, Rs, PHt[:, sel], S[np.ix_(sel, sel)], r[sel],
                                                       math.inf)
                if not applied:
                    ok[:] = False
                    return r, H, R, ok, nis
                self._take_update(P1, K, dx, Hs, Rs, "star")
                return r, H, R, ok, nis
        if ok.any():  # one star: a small update
            sel = np.repeat(ok, 3)
            applied, _ = self._apply(r[sel], H[sel], R[np.ix_(sel, sel)], math.inf, "star")
            if not applied:  # a singular S: nothing applied
                ok[:] = False
        return r, H, R, ok, nis

    def update_altitude(self, h_meas_m: float) -> bool:
        self.propagate_covariance()
        if not math.isfinite(h_meas_m):
            self.counts["alt_rejected"] += 1
            self.counts["invalid_input"] += 1
            return False
        r_alt = max(self.cfg.altimeter_sigma_m, MIN_ALTIMETER_SIGMA_M) ** 2
        ok, nis = self._apply(np.array([h_meas_m - self.nav.h_m]), _H_ALT, np.array([[r_alt]]), self.gate[1], "alt")
        self.counts["alt_accepted" if ok else "alt_rejected"] += 1
        self.last_nis["alt"] = nis
        return ok

    def update_zupt(self) -> bool:
        """Zero-velocity update: the odometer reports the wheels still."""
        self.propagate_covariance()
        ok, nis = self._apply(-self.nav.v_l_mps, _H_ZUPT, self.cfg.zupt_sigma_mps**2 * np.eye(3), self.gate[3],
                              "zupt")
        self.counts["zupt_accepted" if ok else "zupt_rejected"] += 1
        self.last_nis["zupt"] = nis
        return ok

    def update_speed(self, speed_mps: float) -> bool:
        """Scalar speed update (eq. 11), used when the vehicle moves."""
        self.propagate_covariance()
        v = self.nav.v_l_mps
        sp = float(np.linalg.norm(v))
        if not math.isfinite(speed_mps):
            self.counts["speed_rejected"] += 1
            self.counts["invalid_input"] += 1
            return False
        if sp < self.cfg.speed_update_min_mps:
            return False  # |v| is not differentiable at rest; the ZUPT covers that case
        c = self.cfg
        slip_mean, r_frac = odometer_slip_model(c.odometer_slip_sigma)
        gain = 1.0 + float(self.sens[_S["odo"]][0]) + slip_mean  # the odometer reads gain |v|
        H = np.zeros((1, N_ERR))
        H[0, 3:6] = gain * v / sp
        H[0, IDX["odo"].start] = sp
        r_speed = max(c.odometer_sigma_mps, MIN_SPEED_SIGMA_MPS) ** 2 + r_frac * sp * sp
        ok, nis = self._apply(np.array([speed_mps - gain * sp]), H, np.array([[r_speed]]), self.gate[1], "speed")
        self.counts["speed_accepted" if ok else "speed_rejected"] += 1
        self.last_nis["speed"] = nis
        return ok

    def update_body_velocity(self, speed_mps: float) -> bool:
        """The odometer as a body-frame velocity measurement: a wheeled rover moves along its
        forward axis (case y, :data:`FORWARD_AXIS_C`; the IMU at the rover's reference point, the
        turntable at its home angle while driving), so the case-frame velocity is ``(0, speed, 0)``:
        the forward component is the odometer's speed, the lateral and vertical ones are the
        non-holonomic constraints (1-sigma ``nonholonomic_sigma_mps``).  With ``v_c = mat_lc^T v_l``
        and ``mat_lc_true = (I + [dtheta x]) mat_lc``: ``d v_c = mat_lc^T dv + mat_lc^T [v_l x] dtheta``.
        Counted with the speed updates (one 3-row update per odometer sample)."""
        self.propagate_covariance()
        if not math.isfinite(speed_mps):
            self.counts["speed_rejected"] += 1
            self.counts["invalid_input"] += 1
            return False
        c = self.cfg
        slip_mean, r_frac = odometer_slip_model(c.odometer_slip_sigma)
        y_pred, H = body_velocity_prediction(self.nav, self.sens, slip_mean)
        y = np.zeros(3)
        y[FORWARD_AXIS_C] = speed_mps
        r = np.full(3, max(c.nonholonomic_sigma_mps, MIN_SPEED_SIGMA_MPS) ** 2)
        r[FORWARD_AXIS_C] = max(c.odometer_sigma_mps, MIN_SPEED_SIGMA_MPS) ** 2 + r_frac * y_pred[FORWARD_AXIS_C] ** 2
        ok, nis = self._apply(y - y_pred, H, np.diag(r), self.gate[3], "speed")
        self.counts["speed_accepted" if ok else "speed_rejected"] += 1
        self.last_nis["speed"] = nis
        return ok

    # -- outputs ----------------------------------------------------------------------
    def enu_scales(self) -> tuple[float, float]:
        """``(a, b)``: metres per radian of longitude east, ``(R_p + h) cos(lat)``, and of latitude north,
        ``R_m + h``."""
        rm, rp = radii_of_curvature(self.body, self.nav.lat_rad)
        h = self.nav.h_m
        return (rp + h) * math.cos(self.nav.lat_rad), rm + h

    def position_cov_enu_m2(self) -> np.ndarray:
        """``J P J^T`` of the position block with ``J = [[0, a, 0], [b, 0, 0], [0, 0, 1]]``
        (:meth:`enu_scales`), multiplied out: entry ``(i, j)`` is ``(s_i P[p_i, p_j]) s_j``, ``s = (a, b, 1)``,
        ``p = (1, 0, 2)`` (a matrix product adds the zeros' products too, which change nothing)."""
        a, b = self.enu_scales()
        s = np.array([a, b, 1.0])
        return (s[:, None] * self.P[np.ix_(_ENU_ROWS, _ENU_ROWS)]) * s[None, :]

    def astronomic(self) -> tuple[float, float, float, float]:
        """``(Phi, Lambda, sigma_north_m, sigma_east_m)``: the astronomic position the stars and the
        sensed vertical fix directly, ``Phi = lat + xi``, ``Lambda = lon + eta / cos(lat)``, with the
        deflection of the filter's field plus its estimate of what the field omits.  Its error
        does not contain the deflection error."""
        lat, lon, h = self.nav.lat_rad, self.nav.lon_rad, self.nav.h_m
        # cells of 1e-7 rad (0.34 m on Mars, 0.17 m on the Moon): the filter's degree-5 field (the shipped
        # scenarios') moves its deflection by 3e-5" across one at the paper's sites, far below the stars' 0.5"
        key = (round(lat, 7), round(lon, 7))
        if self._defl_cache is None or self._defl_cache[0] != key:
            xi_as, eta_as = self.gravity.deflection(lat, lon, h)
            self._defl_cache = (key, xi_as * ARCSEC, eta_as * ARCSEC)
        _, xi_f, eta_f = self._defl_cache
        d = self.sens[_S["dfl"]]
        cl = math.cos(lat)
        rm, rp = radii_of_curvature(self.body, lat)
        i, P = IDX["dfl"].start, self.P
        var_n = P[0, 0] + P[i, i] + 2.0 * P[0, i]
        var_e = cl * cl * P[1, 1] + P[i + 1, i + 1] + 2.0 * cl * P[1, i + 1]
        return (lat + xi_f + d[0], lon + (eta_f + d[1]) / cl, (rm + h) * math.sqrt(max(var_n, 0.0)),
                (rp + h) * math.sqrt(max(var_e, 0.0)))

    def sigmas(self) -> np.ndarray:
        # np.maximum is what np.clip(d, 0.0, None) calls (numpy's _methods._clip), without its wrappers
        return np.sqrt(np.maximum(self.P.diagonal(), 0.0))

    def healthy(self) -> bool:
        """Covariance and state finite, the covariance's diagonal non-negative.  A finite sum of every
        entry says they all are (a NaN or infinity makes the sum one); a sum that is not finite, which
        finite entries of more than 1e308 can also give, is settled entry by entry."""
        P, nav = self.P, self.nav
        if not float(P.diagonal().min()) >= 0.0:  # also a NaN on the diagonal
            return False
        total = float(P.sum()) + float(self.sens.sum()) + nav.lat_rad + nav.lon_rad + nav.h_m + float(
            nav.v_l_mps.sum()) + float(nav.q_lc.sum())
        if math.isfinite(total):
            return True
        return bool(np.all(np.isfinite(P)) and np.all(np.isfinite(nav.as_vector())) and np.all(np.isfinite(self.sens)))

    # -- state --------------------------------------------------------------------------
    def get_state(self) -> dict:
        return {
            "nav": self.nav.as_vector(), "sens": self.sens.copy(), "P": self.P.copy(), "t_nav_s": self.t_nav_s,
            "acc": (self._acc_dt, self._acc_dv.copy(), self._acc_dth.copy()),
            "last_f_omega_meas": (self._last_f_meas.copy(), self._last_omega_meas.copy()),
            "counts": dict(self.counts), "last_nis": dict(self.last_nis),
            "last_star_innov": self.last_star_innov.copy(),
            "gcache": (self.mech._g.key, self.mech._g.g0.copy(), self.mech._g.grad_up),
            "gcache_grad_ne": self.mech._g.grad_ne.copy(),
            "turn": None if self._turn is None else {k: v.copy() for k, v in self._turn.items()},
            "omega_c": self._omega_c.copy(),
            "mech_prev": None if self.mech.prev is None else (self.mech.prev[0].copy(), self.mech.prev[1].copy()),
            # the field's deflection as first computed in its 1e-7 rad cell (astronomic()): a resume reuses it
            "defl_cache": None if self._defl_cache is None else (list(self._defl_cache[0]), *self._defl_cache[1:]),
        }

    def set_state(self, st: dict) -> None:
        self.nav = NavState.from_vector(st["nav"])
        self.sens = np.array(st["sens"], dtype=float)
        self.P = np.array(st["P"], dtype=float)
        self.p_version += 1
        self._corr = None
        self._sync_models()
        self.t_nav_s = float(st["t_nav_s"])
        self._acc_dt, dv, dth = st["acc"]
        self._acc_dv, self._acc_dth = np.array(dv), np.array(dth)
        a, w = st["last_f_omega_meas"]
        self._last_f_meas, self._last_omega_meas = np.array(a), np.array(w)
        self.counts = dict(st["counts"])
        self.last_nis = dict(st["last_nis"])
        self.last_star_innov = np.array(st["last_star_innov"])
        key, g0, grad = st["gcache"]
        self.mech._g.key, self.mech._g.g0, self.mech._g.grad_up = key, np.array(g0), grad
        grad_ne = st.get("gcache_grad_ne")
        if grad_ne is not None:
            self.mech._g.grad_ne = np.array(grad_ne, dtype=float)
        elif self.mech._g.horizontal_gradient:  # a state from before the horizontal gradient was kept
            self.mech._g.key = None  # evaluate the field and its gradient afresh at the next interval
        turn = st.get("turn")
        self._turn = None if turn is None else {k: np.array(v, dtype=float) for k, v in turn.items()}
        self._omega_c = np.array(st.get("omega_c", np.zeros(3)), dtype=float)
        prev = st.get("mech_prev")
        self.mech.prev = None if prev is None else (np.array(prev[0], dtype=float), np.array(prev[1], dtype=float))
        dc = st.get("defl_cache")
        self._defl_cache = None if dc is None else (tuple(float(x) for x in dc[0]), float(dc[1]), float(dc[2]))
