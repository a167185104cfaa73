"""FMU slave: replay of the `imu` outputs from a sensor log (see sains.blocks.replay)."""

from sains.blocks.replay import ReplayImu
from pythonfmu import Fmi2Slave  # noqa: F401 - pythonfmu looks the base class up in this module
from sains_fmi import SainsSlave


class SainsReplayImu(SainsSlave):
    block_class = ReplayImu
