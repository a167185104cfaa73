"""Quaternions: Hamilton product, scalar last (the paper's ordering).

``q = [q1, q2, q3, q4]``, ``q4`` the scalar.  ``quat_to_mat(q_lc)`` is
``mat_lc`` (c-components to l-components) and ``quat_mult(a, b)`` composes
so that ``quat_to_mat(quat_mult(a, b)) == quat_to_mat(a) @ quat_to_mat(b)``.
The paper's ``B(Q)`` of equation (21) is :func:`b_matrix`, and
``dq/dt = 1/2 B(q) omega`` is ``1/2 quat_mult(q, [omega, 0])``.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["quat_mult", "quat_to_mat", "mat_to_quat", "rotvec_to_quat", "quat_to_rotvec",
           "b_matrix", "quat_conj", "quat_normalize", "as_floats"]


def as_floats(v):
    """The components of ``v`` as Python floats when it is a numpy array (``tolist``: the scalar
    arithmetic of the hot paths is several times faster on them than on numpy scalars, with the same
    IEEE results); any other sequence as it is."""
    return v.tolist() if type(v) is np.ndarray else v


def quat_mult(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product ``a (x) b`` (scalar last)."""
    ax, ay, az, aw = as_floats(a)
    bx, by, bz, bw = as_floats(b)
    return np.array([
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
        aw * bw - ax * bx - ay * by - az * bz,
    ])


def quat_conj(q: np.ndarray) -> np.ndarray:
    return np.array([-q[0], -q[1], -q[2], q[3]])


def quat_normalize(q: np.ndarray) -> np.ndarray:
    q = np.asarray(q, dtype=float)
    n = math.sqrt(float(q @ q))
    q = q / n
    return q if q[3] >= 0.0 else -q


def quat_to_mat(q: np.ndarray) -> np.ndarray:
    """Rotation matrix of a unit quaternion (the transpose of the paper's eq. 22)."""
    x, y, z, w = as_floats(q)
    return np.array([
        [1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - z * w), 2.0 * (x * z + y * w)],
        [2.0 * (x * y + z * w), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - x * w)],
        [2.0 * (x * z - y * w), 2.0 * (y * z + x * w), 1.0 - 2.0 * (x * x + y * y)],
    ])


def mat_to_quat(m: np.ndarray) -> np.ndarray:
    """Unit quaternion (scalar last, q4 >= 0) of a rotation matrix (Shepperd's method)."""
    m = np.asarray(m, dtype=float).tolist()  # Python floats: the same arithmetic, faster
    tr = m[0][0] + m[1][1] + m[2][2]
    cands = [tr, m[0][0], m[1][1], m[2][2]]
    k = cands.index(max(cands))  # the first of the largest, as np.argmax
    if k == 0:
        w = 0.5 * math.sqrt(1.0 + tr)
        f = 0.25 / w
        q = [(m[2][1] - m[1][2]) * f, (m[0][2] - m[2][0]) * f, (m[1][0] - m[0][1]) * f, w]
    elif k == 1:
        x = 0.5 * math.sqrt(1.0 + 2 * m[0][0] - tr)
        f = 0.25 / x
        q = [x, (m[0][1] + m[1][0]) * f, (m[0][2] + m[2][0]) * f, (m[2][1] - m[1][2]) * f]
    elif k == 2:
        y = 0.5 * math.sqrt(1.0 + 2 * m[1][1] - tr)
        f = 0.25 / y
        q = [(m[0][1] + m[1][0]) * f, y, (m[1][2] + m[2][1]) * f, (m[0][2] - m[2][0]) * f]
    else:
        z = 0.5 * math.sqrt(1.0 + 2 * m[2][2] - tr)
        f = 0.25 / z
        q = [(m[0][2] + m[2][0]) * f, (m[1][2] + m[2][1]) * f, z, (m[1][0] - m[0][1]) * f]
    return quat_normalize(np.array(q))


def rotvec_to_quat(v: np.ndarray) -> np.ndarray:
    """Quaternion of a rotation vector (axis * angle), exact."""
    v = np.asarray(v, dtype=float)
    ang = math.sqrt(float(v @ v))
    if ang < 1e-8:
        # series to fourth order: sin(a/2)/a = 1/2 - a^2/48, cos(a/2) = 1 - a^2/8
        s = 0.5 - ang * ang / 48.0
        c = 1.0 - ang * ang / 8.0
    else:
        s = math.sin(0.5 * ang) / ang
        c = math.cos(0.5 * ang)
    return np.array([v[0] * s, v[1] * s, v[2] * s, c])


def quat_to_rotvec(q: np.ndarray) -> np.ndarray:
    """Rotation vector of a unit quaternion (angle in [0, pi])."""
    q = quat_normalize(q)
    s = math.sqrt(float(q[:3] @ q[:3]))
    if s < 1e-12:
        return 2.0 * q[:3]
    ang = 2.0 * math.atan2(s, q[3])
    return q[:3] * (ang / s)


def b_matrix(q: np.ndarray) -> np.ndarray:
    """The paper's ``B(Q)`` (eq. 21): ``quat_mult(q, [w, 0]) == b_matrix(q) @ w``."""
    q1, q2, q3, q4 = q
    return np.array([[q4, -q3, q2], [q3, q4, -q1], [-q2, q1, q4], [-q1, -q2, -q3]])
