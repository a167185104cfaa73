"""FMU slave: replay of the `star_sensor` outputs from a sensor log (see sains.blocks.replay)."""

from sains.blocks.replay import ReplayStarSensor
from pythonfmu import Fmi2Slave  # noqa: F401 - pythonfmu looks the base class up in this module
from sains_fmi import SainsSlave


class SainsReplayStarSensor(SainsSlave):
    block_class = ReplayStarSensor
