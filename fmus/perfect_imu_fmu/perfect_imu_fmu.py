"""FMU slave: the error-free `perfect_imu` block, with the IMU's interface (see sains.blocks.perfect_imu)."""

from sains.blocks.perfect_imu import PerfectImu
from pythonfmu import Fmi2Slave  # noqa: F401 - pythonfmu looks the base class up in this module
from sains_fmi import SainsSlave


class SainsPerfectImu(SainsSlave):
    block_class = PerfectImu
