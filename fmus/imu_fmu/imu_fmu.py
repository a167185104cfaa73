"""FMU slave: the sains `imu` block (see sains.blocks.imu)."""

from sains.blocks import Imu
from pythonfmu import Fmi2Slave  # noqa: F401 - pythonfmu looks the base class up in this module
from sains_fmi import SainsSlave


class SainsImu(SainsSlave):
    block_class = Imu
