"""FMU slave: the sains `ekf` block, the SAINS extended Kalman filter (see sains.blocks.ekf)."""

from sains.blocks import SainsEkfBlock
from pythonfmu import Fmi2Slave  # noqa: F401 - pythonfmu looks the base class up in this module
from sains_fmi import SainsSlave


class SainsEkf(SainsSlave):
    block_class = SainsEkfBlock
