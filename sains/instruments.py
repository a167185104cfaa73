"""Instrument error models: the paper's equations (1)-(9) and Tables 1-2.

Accelerometers, gyros and the star camera share one systematic-error form:

    measured = (I + Y(nu) + Xi(xi)) (true + b)          (eqs. 1, 4, 7)

with ``Y`` the non-orthogonality matrix of equation (2) built from the six
terms ``nu = [xy, xz, yx, yz, zx, zy]``::

    Y = [[ 0,    nu_xz, -nu_xy],
         [-nu_yz, 0,     nu_yx],
         [ nu_zy, -nu_zx, 0   ]]

``Xi = diag(xi)`` the scale-factor errors and ``b`` the biases, all random
constants; the IMU adds white noise inside the parentheses, the star camera
adds it outside (eq. 9).  The first-order inverse used by the navigation
equations is ``true = (I - Y - Xi) measured - b`` (eqs. 3 and 6).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from .attitude import as_floats
from .units import (arcsec_to_rad, deg_per_h_to_radps, deg_per_rth_to_radps_per_rthz, mg_to_mps2,
                    ppm_to_ratio, ug_per_rthz_to_mps2_per_rthz)

__all__ = [
    "nonorthogonality_matrix", "nonorthogonality_jacobian", "ImuGrade", "IMU_GRADES",
    "apply_errors", "remove_errors", "TriadErrors",
]


def nonorthogonality_matrix(nu: np.ndarray) -> np.ndarray:
    """The matrix ``Y`` of equation (2) from ``nu = [xy, xz, yx, yz, zx, zy]``."""
    xy, xz, yx, yz, zx, zy = as_floats(nu)
    return np.array([[0.0, xz, -xy], [-yz, 0.0, yx], [zy, -zx, 0.0]])


def nonorthogonality_jacobian(v: np.ndarray) -> np.ndarray:
    """``d(Y(nu) v)/d nu`` (3 x 6): ``Y(nu) @ v == nonorthogonality_jacobian(v) @ nu``."""
    x, y, z = as_floats(v)
    return np.array([
        [-z, y, 0.0, 0.0, 0.0, 0.0],
        [0.0, 0.0, z, -x, 0.0, 0.0],
        [0.0, 0.0, 0.0, 0.0, -y, x],
    ])


@dataclass(frozen=True)
class TriadErrors:
    """Systematic errors of one sensor triad (SI: m/s^2, rad/s or unit vector; ratios; rad)."""

    bias: np.ndarray  # (3,)
    scale: np.ndarray  # (3,) scale-factor errors xi
    nonorth: np.ndarray  # (6,) nu = [xy, xz, yx, yz, zx, zy]

    def matrix(self) -> np.ndarray:
        """``I + Y + Xi``."""
        return np.eye(3) + nonorthogonality_matrix(self.nonorth) + np.diag(self.scale)

    def inverse_matrix(self) -> np.ndarray:
        """First-order inverse ``I - Y - Xi`` (eqs. 3, 6)."""
        return np.eye(3) - nonorthogonality_matrix(self.nonorth) - np.diag(self.scale)

    @classmethod
    def draw(cls, rng: np.random.Generator, bias_sigma: float, scale_sigma: float,
             nonorth_sigma: float) -> "TriadErrors":
        """Zero-mean Gaussian random constants (the paper's model)."""
        return cls(bias_sigma * rng.standard_normal(3), scale_sigma * rng.standard_normal(3),
                   nonorth_sigma * rng.standard_normal(6))

    @classmethod
    def zero(cls) -> "TriadErrors":
        return cls(np.zeros(3), np.zeros(3), np.zeros(6))

    def as_vector(self) -> np.ndarray:
        return np.concatenate([self.bias, self.scale, self.nonorth])


def apply_errors(true: np.ndarray, err: TriadErrors, noise: np.ndarray | float = 0.0) -> np.ndarray:
    """Equations (1)/(4): ``(I + Y + Xi)(true + b + noise)``; ``true`` may be (n, 3)."""
    return (np.asarray(true) + err.bias + noise) @ err.matrix().T


def remove_errors(measured: np.ndarray, err: TriadErrors) -> np.ndarray:
    """Equations (3)/(6): ``(I - Y - Xi) measured - b``."""
    return np.asarray(measured) @ err.inverse_matrix().T - err.bias


@dataclass(frozen=True)
class ImuGrade:
    """An IMU error specification in SI units.

    Noise is the root PSD: ``accel_noise_mps2_per_rthz`` (= velocity random
    walk in m/s/sqrt(s)) and ``gyro_noise_radps_per_rthz`` (= angle random walk,
    rad/sqrt(s)); a sample at interval ``dt`` has sigma ``noise / sqrt(dt)``,
    the paper's intensity ``V/dt``.  The field names are the IMU block's
    parameter names: :meth:`values` is the one place a grade becomes numbers.
    """

    name: str
    accel_bias_sigma_mps2: float
    accel_scale_sigma: float
    accel_nonorth_sigma_rad: float
    accel_noise_mps2_per_rthz: float
    gyro_bias_sigma_radps: float
    gyro_scale_sigma: float
    gyro_nonorth_sigma_rad: float
    gyro_noise_radps_per_rthz: float

    def values(self) -> dict[str, float]:
        """The grade as IMU parameter values (port name -> SI value)."""
        return {k: v for k, v in asdict(self).items() if k != "name"}


def _grade(name, *, accel_bias_sigma_mg, accel_scale_sigma_ppm, accel_nonorth_sigma_arcsec,
           accel_noise_ug_per_rthz, gyro_bias_sigma_deg_per_h, gyro_scale_sigma_ppm, gyro_nonorth_sigma_arcsec,
           gyro_noise_deg_per_rth) -> ImuGrade:
    """A grade from a data sheet, in the sheet's (and the scenario files') units."""
    return ImuGrade(
        name,
        mg_to_mps2(accel_bias_sigma_mg), ppm_to_ratio(accel_scale_sigma_ppm), arcsec_to_rad(accel_nonorth_sigma_arcsec),
        ug_per_rthz_to_mps2_per_rthz(accel_noise_ug_per_rthz),
        deg_per_h_to_radps(gyro_bias_sigma_deg_per_h), ppm_to_ratio(gyro_scale_sigma_ppm),
        arcsec_to_rad(gyro_nonorth_sigma_arcsec), deg_per_rth_to_radps_per_rthz(gyro_noise_deg_per_rth),
    )


IMU_GRADES = {
    # Honeywell MIMU, the paper's Table 1 (Honeywell product sheet 1999)
    "mimu": _grade("mimu", accel_bias_sigma_mg=0.1, accel_scale_sigma_ppm=175.0, accel_nonorth_sigma_arcsec=14.0,
                   accel_noise_ug_per_rthz=10.0, gyro_bias_sigma_deg_per_h=0.05, gyro_scale_sigma_ppm=5.0,
                   gyro_nonorth_sigma_arcsec=25.0, gyro_noise_deg_per_rth=0.01),
    # Litton LN-100S, the paper's Table 2 (Litton LN-100S sheet 2001)
    "ln100s": _grade("ln100s", accel_bias_sigma_mg=0.025, accel_scale_sigma_ppm=100.0,
                     accel_nonorth_sigma_arcsec=1.0, accel_noise_ug_per_rthz=5.0, gyro_bias_sigma_deg_per_h=0.001,
                     gyro_scale_sigma_ppm=1.0, gyro_nonorth_sigma_arcsec=1.0, gyro_noise_deg_per_rth=0.0006),
}
