"""An error-free IMU with the interface of :class:`~sains.blocks.imu.Imu`.

Its increments over a step are the true specific force and rate times the
interval its samples cover, ``dv = f dt_imu`` and ``dtheta = omega dt_imu``
(``dt_imu = n / sample_rate_hz`` for the ``n`` samples in the step, as for the
real IMU): no bias, scale factor, non-orthogonality or noise.  Its truth
outputs (true biases, scale factors, non-orthogonalities) are zero.  It keeps
every parameter of the IMU so that it drops into the IMU's slot with the
scenario's settings; only ``sample_rate_hz`` is used.
"""

from __future__ import annotations

import dataclasses

from .imu import Imu

__all__ = ["PerfectImu"]

_USED = {"sample_rate_hz"}


def _ports():
    out = []
    for p in Imu.PORTS:
        if p.causality == "parameter" and p.name not in _USED:
            p = dataclasses.replace(p, description=f"{p.description} (ignored: error-free IMU)")
        out.append(p)
    return tuple(out)


class PerfectImu(Imu):
    """The IMU with its error model switched off: same sampling, same outputs, no errors."""

    NAME = "perfect_imu"
    DESCRIPTION = "Error-free strapdown IMU: increments f dt and omega dt (no bias, scale, non-orthogonality, noise)"
    PORTS = _ports()

    def _errors_on(self) -> bool:
        return False

    def _noise_on(self) -> bool:
        return False
